#!/usr/bin/env bash
# One swarm across several hosts, emulated on this machine (as root): each host
# is a network namespace with its own /dev/shm (a tmpfs in a private mount
# namespace), joined to the coordinator's host by a veth pair on a Linux bridge
# there, so the only path between hosts is the network. The coordinator runs on
# the first host, a bridge on every other; the run is checked against the
# in-process reference bit for bit, and every namespace, link and file is
# removed afterwards, also when something fails.
#
#   scripts/hosts.sh SCENARIO [--hosts 2|3] [--split "0-9;10-19"] [--out DIR]
#
#   --hosts N    hosts to emulate (default 2); agents split evenly, in order
#   --split S    which agents run where, one range list per host, ';' between
#   --out DIR    the run directory (default runs/hosts/<scenario>); the
#                reference goes to DIR.reference, the hosts file to DIR.hosts.toml
#
# Set GROUNDING_SWARM_BIN_DIR to use already built binaries instead of building.
set -euo pipefail
source "$(dirname "$0")/lib.sh"

scenario=""
hosts=2
split=""
out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --hosts) hosts="${2:?--hosts needs a number}"; shift 2 ;;
    --split) split="${2:?--split needs ranges}"; shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,/^set -/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "$script: unknown option $1" >&2; exit 2 ;;
    *) [ -z "$scenario" ] || { echo "$script: one scenario only" >&2; exit 2; }; scenario="$1"; shift ;;
  esac
done
[ -n "$scenario" ] || { echo "$script: give a scenario file" >&2; exit 2; }
[ -f "$scenario" ] || { echo "$script: $scenario: no such file" >&2; exit 2; }
case "$hosts" in 2|3) ;; *) echo "$script: --hosts is 2 or 3" >&2; exit 2 ;; esac
if [ "$(id -u)" != 0 ]; then
  echo "$script: needs root (network namespaces and private /dev/shm mounts)" >&2
  exit 2
fi
for tool in ip unshare mount; do
  command -v "$tool" >/dev/null || { echo "$script: needs $tool" >&2; exit 2; }
done

build
cargo_bridge() {
  if [ -z "${GROUNDING_SWARM_BIN_DIR:-}" ]; then
    cargo build --release --quiet -p bridge --manifest-path "$root/Cargo.toml"
  fi
}
cargo_bridge
n=$("$bin/coordinator" check "$scenario" | awk '{ print $2 }')
name=$("$bin/coordinator" check "$scenario" | awk '{ print $1 }')
out="${out:-runs/hosts/$name}"
mkdir -p "$(dirname "$out")"
out="$(cd "$(dirname "$out")" && pwd)/$(basename "$out")"

# Names unique to this run: namespaces are global, addresses are not (each
# namespace has its own stack).
tag="gs$$"
letters=(a b c)
work="$(mktemp -d)"
declare -a pids=()
cleanup() {
  local rc=$?
  for p in "${pids[@]:-}"; do [ -n "$p" ] && kill "$p" 2>/dev/null || true; done
  for i in $(seq 0 $((hosts - 1))); do
    local ns="$tag${letters[$i]}"
    if ip netns list | grep -qw "$ns"; then
      # Whatever still runs in it goes with it.
      for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
      ip netns del "$ns" 2>/dev/null || true
    fi
  done
  rm -rf "$work"
  exit $rc
}
trap cleanup EXIT INT TERM

# The hosts file: agents split evenly unless --split says otherwise.
if [ -z "$split" ]; then
  per=$(( (n + hosts - 1) / hosts ))
  parts=()
  for i in $(seq 0 $((hosts - 1))); do
    lo=$((i * per)); hi=$(( (i + 1) * per - 1 )); [ $hi -lt $n ] || hi=$((n - 1))
    parts+=("$lo-$hi")
  done
  split=$(IFS=';'; echo "${parts[*]}")
fi
IFS=';' read -r -a ranges <<< "$split"
[ "${#ranges[@]}" = "$hosts" ] || { echo "$script: --split names ${#ranges[@]} hosts, --hosts says $hosts" >&2; exit 2; }
proto=tcp
hostsfile="$out.hosts.toml"
: > "$hostsfile"
for i in $(seq 0 $((hosts - 1))); do
  printf '[[host]]\nname = "%s"\nagents = "%s"\nendpoint = "%s/10.201.0.%d:7447"\n\n' \
    "${letters[$i]}" "${ranges[$i]}" "$proto" $((i + 1)) >> "$hostsfile"
done

# The hosts: namespaces, a bridge in the first, a veth from each other to it.
for i in $(seq 0 $((hosts - 1))); do
  ip netns add "$tag${letters[$i]}"
  ip -n "$tag${letters[$i]}" link set lo up
done
hub="${tag}a"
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

# host I CMD...: runs CMD on host I (its namespace, its own /dev/shm), then
# writes what that /dev/shm still holds to $work/left-I.
host() {
  local i="$1"; shift
  ip netns exec "$tag${letters[$i]}" unshare -m --propagation private sh -c '
    mount -t tmpfs -o size=512m,mode=1777 tmpfs /dev/shm || exit 97
    "$@"; rc=$?
    ls -A /dev/shm > "'"$work"'/left-'"$i"'"
    exit $rc' sh "$@"
}

echo "== $hosts hosts (namespaces $(for i in $(seq 0 $((hosts - 1))); do printf '%s ' "$tag${letters[$i]}"; done| sed 's/ $//')):"
for i in $(seq 0 $((hosts - 1))); do echo "   host ${letters[$i]}: agents ${ranges[$i]}"; done
for i in $(seq 1 $((hosts - 1))); do
  host "$i" "$bin/bridge" "$scenario" --hosts "$hostsfile" --host "${letters[$i]}" \
    --agent-bin "$bin/agent" > "$work/bridge-$i.log" 2>&1 &
  pids+=($!)
done
rc=0
host 0 env GROUNDING_SWARM_BRIDGE="$bin/bridge" \
  "$bin/coordinator" run "$scenario" --hosts "$hostsfile" --out "$out" --force \
  --agent-bin "$bin/agent" --attacker-bin "$bin/attacker" | sed 's/^/  /' || rc=$?
for i in $(seq 1 $((hosts - 1))); do
  brc=0; wait "${pids[$((i - 1))]}" || brc=$?
  pids[$((i - 1))]=""
  if [ "$brc" != 0 ]; then
    echo "  bridge of host ${letters[$i]} exited $brc:"; sed 's/^/    /' "$work/bridge-$i.log"
    rc=1
  fi
done
[ "$rc" = 0 ] || fail "the swarm across $hosts hosts failed (exit $rc)"
for i in $(seq 0 $((hosts - 1))); do
  if [ -s "$work/left-$i" ]; then
    fail "host ${letters[$i]}'s /dev/shm still holds: $(tr '\n' ' ' < "$work/left-$i")"
  fi
done
"$bin/coordinator" simulate "$scenario" --out "$out.reference" --force >/dev/null
if cmp -s "$out/trajectories.csv" "$out.reference/trajectories.csv"; then
  echo "  trajectories across $hosts hosts equal the in-process reference bit for bit"
else
  fail "$out: the trajectories across $hosts hosts differ from the reference simulator's"
fi
finish
