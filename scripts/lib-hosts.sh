# Emulated hosts on this machine (sourced after lib.sh, not run), for
# scripts/hosts.sh and scripts/bench-hosts.sh. As root, each host is a network
# namespace with its own /dev/shm (a tmpfs in a private mount namespace),
# joined to the first host by a veth pair on a Linux bridge there, so the only
# path between hosts is the network. hosts_up makes them, hosts_down removes
# every namespace, link, mount and file (the caller traps it on EXIT).
#
# Set before hosts_up: hosts (how many, 2 or 3). Set by it: tag (the run's
# unique prefix), letters (host names), work (a scratch directory), pids (the
# caller's background processes, killed by hosts_down).

letters=(a b c)
declare -a pids=()
declare -a mounted=()

# need_root: these scripts make namespaces and mounts.
need_root() {
  if [ "$(id -u)" != 0 ]; then
    echo "$script: needs root (network namespaces and private /dev/shm mounts)" >&2
    exit 2
  fi
  local tool
  for tool in ip unshare mount; do
    command -v "$tool" >/dev/null || { echo "$script: needs $tool" >&2; exit 2; }
  done
}

# hosts_down: kills what runs on the hosts and removes them; keeps the exit status.
hosts_down() {
  local rc=$? i p
  for p in "${pids[@]:-}"; do [ -n "$p" ] && kill "$p" 2>/dev/null || true; done
  for i in $(seq 0 $((hosts - 1))); do
    local ns="$tag${letters[$i]}"
    if ip netns list | grep -qw "$ns"; then
      # Whatever still runs in it goes with it.
      for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
      ip netns del "$ns" 2>/dev/null || true
    fi
  done
  for p in "${mounted[@]:-}"; do [ -n "$p" ] && umount "$p" 2>/dev/null || true; done
  rm -rf "$work"
  exit $rc
}

# hosts_up: the namespaces, a Linux bridge on the first host with a veth from
# every other host to it (10.201.0.<i+1>), and each host's /dev/shm.
hosts_up() {
  # Names unique to this run: namespaces are global, addresses are not (each
  # namespace has its own stack).
  tag="gs$$"
  work="$(mktemp -d)"
  trap hosts_down EXIT INT TERM
  local i ns hub="${tag}a"
  for i in $(seq 0 $((hosts - 1))); do
    ip netns add "$tag${letters[$i]}"
    ip -n "$tag${letters[$i]}" link set lo up
  done
  ip -n "$hub" link add br0 type bridge
  ip -n "$hub" addr add 10.201.0.1/24 dev br0
  ip -n "$hub" link set br0 up
  for i in $(seq 1 $((hosts - 1))); do
    ns="$tag${letters[$i]}"
    ip link add "v$tag$i" type veth peer name "w$tag$i"
    ip link set "v$tag$i" netns "$hub"
    ip link set "w$tag$i" netns "$ns"
    ip -n "$hub" link set "v$tag$i" master br0
    ip -n "$hub" link set "v$tag$i" up
    ip -n "$ns" addr add "10.201.0.$((i + 1))/24" dev "w$tag$i"
    ip -n "$ns" link set "w$tag$i" up
  done
  # A tmpfs of its own per host that lives as long as the host, so what a
  # faulted run leaves there is still there for the next run to clean.
  for i in $(seq 0 $((hosts - 1))); do
    mkdir -p "$work/shm-$i"
    mount -t tmpfs -o size=512m,mode=1777 tmpfs "$work/shm-$i"
    mounted+=("$work/shm-$i")
  done
}

# host I CMD...: runs CMD on host I: in its namespace, with its /dev/shm —
# and the swarm's files there too (a GROUNDING_SWARM_SHM from outside, as the
# README test sets, would put every host's in one directory).
host() {
  local i="$1"; shift
  ip netns exec "$tag${letters[$i]}" unshare -m --propagation private sh -c '
    mount --bind "$0" /dev/shm || exit 97
    exec env -u GROUNDING_SWARM_SHM "$@"' "$work/shm-$i" "$@"
}

# hosts_file FILE PROTO RANGE...: the hosts file of the hosts, host i running
# RANGE i; without tls/ the hosts talk unauthenticated, and the file says so
# (fine between namespaces nobody else reaches).
hosts_file() {
  local file="$1" proto="$2" i=0 r
  shift 2
  if [ "$proto" = tcp ]; then echo "insecure = true" > "$file"; else : > "$file"; fi
  for r in "$@"; do
    printf '[[host]]\nname = "%s"\nagents = "%s"\nendpoint = "%s/10.201.0.%d:7447"\n\n' \
      "${letters[$i]}" "$r" "$proto" $((i + 1)) >> "$file"
    i=$((i + 1))
  done
}

now() { date +%s.%N; }

# procs I NAME: how many processes called NAME run on host I.
procs() {
  local c=0 p
  for p in $(ip netns pids "$tag${letters[$1]}" 2>/dev/null); do
    [ "$(cat "/proc/$p/comm" 2>/dev/null)" = "$2" ] && c=$((c + 1))
  done
  echo "$c"
}

# shm_clean WHEN: every host's /dev/shm is empty.
shm_clean() {
  local i left
  for i in $(seq 0 $((hosts - 1))); do
    left=$(ls -A "$work/shm-$i")
    [ -z "$left" ] || fail "$1: host ${letters[$i]}'s /dev/shm still holds: $(echo $left)"
  done
}
