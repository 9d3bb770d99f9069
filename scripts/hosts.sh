#!/usr/bin/env bash
# One swarm across several hosts, emulated on this machine (as root): each host
# is a network namespace with its own /dev/shm (a tmpfs in a private mount
# namespace), joined to the coordinator's host by a veth pair on a Linux bridge
# there, so the only path between hosts is the network (scripts/lib-hosts.sh).
# The coordinator runs on the first host, a bridge on every other; the run is
# checked against the in-process reference bit for bit, and every namespace,
# link and file is removed afterwards, also when something fails.
#
#   scripts/hosts.sh SCENARIO [--hosts 2|3] [--split "0-9;10-19"] [--out DIR] [--join]
#                    [--tls [--intruder]] [--attack-on-b] [--fault F]
#
#   --hosts N    hosts to emulate (default 2); agents split evenly, in order
#   --split S    which agents run where, one range list per host, ';' between
#   --out DIR    the run directory (default runs/hosts/<scenario>); the
#                reference goes to DIR.reference, the hosts file to DIR.hosts.toml
#   --join       the other hosts' agents are started by hand (`agent --swarm
#                NAME --id I` on their host, 5 s after the coordinator), their
#                bridges wait for them
#   --tls        TLS with mutual certificates between the hosts
#                (scripts/tls-credentials.sh makes a throw-away CA and a pair
#                per host); --intruder also runs a zenoh peer without a
#                certificate that tries to inject states and ticks
#   --attack-on-b  attackers on host b, through its own port, during a run
#                paced at 100 steps/s: one freezes host b's first agent at
#                step 200 (it must be applied, and the reference is the
#                scenario with that attack at the step it applied), one names
#                agent 0 on host a (it must be refused: a host's port grounds
#                that host's agents); both are in attacks.jsonl with host "b"
#   --fault F    first a run with a fault on host b — kill-bridge (SIGKILL its
#                bridge mid-run), link-down (its veth down mid-run), no-join
#                (its bridge never starts), other-scenario (its bridge is given
#                another scenario) — which must end within 5 s with exit 1
#                naming host b (and the step), host b's agents gone within 5 s;
#                then the normal run on the same hosts, which must start clean
#
# Set GROUNDING_SWARM_BIN_DIR to use already built binaries instead of building.
set -euo pipefail
source "$(dirname "$0")/lib.sh"
source "$(dirname "$0")/lib-hosts.sh"

scenario=""
hosts=2
split=""
out=""
fault=none
tls=0
intruder=0
join=0
# Seconds before the agents started by hand (--join) are: past the 2 s after
# which a bridge gives up on a silent host.
join_late=5
attack_b=0
while [ $# -gt 0 ]; do
  case "$1" in
    --hosts) hosts="${2:?--hosts needs a number}"; shift 2 ;;
    --split) split="${2:?--split needs ranges}"; shift 2 ;;
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --fault) fault="${2:?--fault needs a kind}"; shift 2 ;;
    --join) join=1; shift ;;
    --tls) tls=1; shift ;;
    --intruder) intruder=1; shift ;;
    --attack-on-b) attack_b=1; shift ;;
    -h|--help) sed -n '2,/^set -/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) echo "$script: unknown option $1" >&2; exit 2 ;;
    *) [ -z "$scenario" ] || { echo "$script: one scenario only" >&2; exit 2; }; scenario="$1"; shift ;;
  esac
done
[ -n "$scenario" ] || { echo "$script: give a scenario file" >&2; exit 2; }
[ -f "$scenario" ] || { echo "$script: $scenario: no such file" >&2; exit 2; }
case "$hosts" in 2|3) ;; *) echo "$script: --hosts is 2 or 3" >&2; exit 2 ;; esac
case "$fault" in none|kill-bridge|link-down|no-join|other-scenario) ;;
  *) echo "$script: --fault is kill-bridge, link-down, no-join or other-scenario" >&2; exit 2 ;; esac
need_root

build
# The intruder is an example; --workspace, as the tests build it, reuses their build.
[ "$intruder" = 0 ] || [ -n "${GROUNDING_SWARM_BIN_DIR:-}" ] ||
  cargo build --release --quiet --workspace --example intruder --manifest-path "$root/Cargo.toml"
n=$("$bin/coordinator" check "$scenario" | awk '{ print $2 }')
name=$("$bin/coordinator" check "$scenario" | awk '{ print $1 }')
out="${out:-runs/hosts/$name}"
mkdir -p "$(dirname "$out")"
out="$(cd "$(dirname "$out")" && pwd)/$(basename "$out")"

hosts_up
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
proto=tcp; [ "$tls" = 0 ] || proto=tls
[ "$intruder" = 0 ] || [ "$tls" = 1 ] || { echo "$script: --intruder needs --tls" >&2; exit 2; }
hostsfile="$out.hosts.toml"
hosts_file "$hostsfile" "$proto" "${ranges[@]}"

# TLS: a throw-away CA and a pair per host, in the scratch directory.
tlsargs=()
tlsenv=()
if [ "$tls" = 1 ]; then
  "$root/scripts/tls-credentials.sh" "$work/tls" "${letters[@]:0:$hosts}" >/dev/null
  tlsargs=(--tls-dir "$work/tls")
  tlsenv=(GROUNDING_SWARM_TLS_DIR="$work/tls")
fi

# ids RANGES: the agent ids of a range list ("1-5,8-13"), one per line.
ids() {
  local r lo hi
  IFS=',' read -r -a parts <<< "$1"
  for r in "${parts[@]}"; do
    lo="${r%-*}"; hi="${r#*-}"
    seq "$lo" "$hi"
  done
}

# run FAULT: one run across the hosts (FAULT none, kill-bridge, link-down,
# no-join or other-scenario); sets $rc (the coordinator's exit) and, for a
# fault, $took (seconds from the fault to the coordinator's exit) and $gone
# (seconds from the fault until host b ran no agent).
run() {
  local fault="$1" i bscenario="$scenario" extra=()
  pids=()
  joined=()
  if [ "$fault" = other-scenario ]; then
    bscenario="$work/other.toml"
    { cat "$scenario"; echo "# another scenario: its text differs"; } > "$bscenario"
  fi
  [ "$fault" = none ] || extra=(--rate 100 --join-timeout 3)
  [ "$fault" != none ] || [ "$attack_b" = 0 ] || extra=(--rate 100)
  for i in $(seq 1 $((hosts - 1))); do
    local s="$scenario"; [ "$i" = 1 ] && s="$bscenario"
    if [ "$fault" = no-join ] && [ "$i" = 1 ]; then pids+=(""); continue; fi
    local joinargs=(--agent-bin "$bin/agent")
    [ "$join" = 0 ] || joinargs=(--join)
    host "$i" "$bin/bridge" "$s" --hosts "$hostsfile" --host "${letters[$i]}" \
      "${joinargs[@]}" "${tlsargs[@]}" > "$work/bridge-$i.log" 2>&1 &
    pids+=($!)
  done
  local t0; t0=$(now)
  host 0 env GROUNDING_SWARM_BRIDGE="$bin/bridge" "${tlsenv[@]}" \
    "$bin/coordinator" run "$scenario" --hosts "$hostsfile" --out "$out" --force \
    --agent-bin "$bin/agent" --attacker-bin "$bin/attacker" "${extra[@]}" \
    > "$work/coordinator.out" 2> "$work/coordinator.err" &
  local coordinator=$!
  local at="$t0"
  if [ "$join" = 1 ]; then
    # Started by hand on their hosts, well after the hub's patience with a
    # silent host: their bridges must tell the hub they live meanwhile.
    sleep "$join_late"
    local id
    for i in $(seq 1 $((hosts - 1))); do
      for id in $(ids "${ranges[$i]}"); do
        host "$i" "$bin/agent" --swarm "$name" --id "$id" >> "$work/agents-$i.log" 2>&1 &
        joined+=($!)
      done
    done
  fi
  if [ "$fault" = none ] && [ "$intruder" = 1 ]; then
    # From host b's network, without credentials: forged states for the hub,
    # forged ticks for host b.
    local intruder_bin="$bin/intruder"; [ -x "$intruder_bin" ] || intruder_bin="$bin/examples/intruder"
    ip netns exec "${tag}b" "$intruder_bin" "$name" b "tls/10.201.0.1:7447" 2 "$work/tls/ca.pem" \
      > "$work/intruder.out" 2> "$work/intruder.err" || true
    sed 's/^/  /' "$work/intruder.out"
  fi
  if [ "$fault" = none ] && [ "$attack_b" = 1 ]; then
    # Through host b's own port, while the swarm runs (they wait for its boards).
    attack_node=$(ids "${ranges[1]}" | head -n 1)
    attack_other=$(ids "${ranges[0]}" | head -n 1)
    refused_rc=0
    host 1 "$bin/attacker" --swarm "$name" --node "$attack_other" --at 150 --wait-for-swarm 10 freeze \
      > "$work/attack-refused.out" 2>&1 || refused_rc=$?
    attack_rc=0
    host 1 "$bin/attacker" --swarm "$name" --node "$attack_node" --at 200 --wait-for-swarm 10 freeze \
      > "$work/attack.out" 2>&1 || attack_rc=$?
  fi
  case "$fault" in
    kill-bridge|link-down)
      # Into the run: x(0) joined and stepping at 100 steps per second.
      sleep 1.5
      at=$(now)
      if [ "$fault" = kill-bridge ]; then
        for p in $(ip netns pids "${tag}b"); do
          [ "$(cat "/proc/$p/comm" 2>/dev/null)" = bridge ] && kill -KILL "$p"
        done
      else
        ip -n "${tag}b" link set "w${tag}1" down
      fi
      # Host b's agents stop by themselves once nobody refreshes their heartbeat.
      gone=""
      while [ -z "$gone" ]; do
        if [ "$(procs 1 agent)" = 0 ]; then gone=$(awk -v a="$at" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'); fi
        awk -v a="$at" -v b="$(now)" 'BEGIN { exit !(b - a > 10) }' && gone=never
        sleep 0.05
      done
      ;;
  esac
  rc=0; wait "$coordinator" || rc=$?
  took=$(awk -v a="$at" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }')
  sed 's/^/  /' "$work/coordinator.out"
  for i in $(seq 1 $((hosts - 1))); do
    local p="${pids[$((i - 1))]}" brc=0
    [ -n "$p" ] || continue
    wait "$p" || brc=$?
    pids[$((i - 1))]=""
    if [ "$brc" != 0 ] && [ "$fault" = none ]; then
      echo "  bridge of host ${letters[$i]} exited $brc:"; sed 's/^/    /' "$work/bridge-$i.log"
      rc=1
    fi
  done
  # Agents started by hand end with the run (exit 0 when it completed).
  for p in "${joined[@]:-}"; do
    [ -n "$p" ] || continue
    local arc=0
    wait "$p" || arc=$?
    if [ "$arc" != 0 ] && [ "$fault" = none ]; then
      echo "  an agent started by hand exited $arc:"; sed 's/^/    /' "$work"/agents-*.log; rc=1
    fi
  done
  [ "$fault" = link-down ] && ip -n "${tag}b" link set "w${tag}1" up
  return 0
}

echo "== $hosts hosts (namespaces $(for i in $(seq 0 $((hosts - 1))); do printf '%s ' "$tag${letters[$i]}"; done| sed 's/ $//')):"
for i in $(seq 0 $((hosts - 1))); do echo "   host ${letters[$i]}: agents ${ranges[$i]}"; done
if [ "$fault" != none ]; then
  run "$fault"
  said=$(grep -v '^\s*$' "$work/coordinator.err" | tail -n 1)
  echo "  fault $fault: the coordinator exited $rc after ${took} s: $said"
  [ -z "${GS_HOSTS_DEBUG:-}" ] || cat "$work/coordinator.err" "$work"/bridge-*.log >&2
  [ "$rc" = 1 ] || fail "fault $fault: the coordinator exited $rc, not 1"
  awk -v t="$took" 'BEGIN { exit !(t <= 5) }' || fail "fault $fault: the coordinator took $took s to exit (5 s allowed)"
  case "$fault" in
    kill-bridge|link-down)
      echo "  fault $fault: host b's agents gone after $gone s"
      [ "$gone" != never ] && awk -v t="$gone" 'BEGIN { exit !(t <= 5) }' ||
        fail "fault $fault: host b's agents still ran $gone s after the fault (5 s allowed)"
      grep -q 'host "b"' <<< "$said" || fail "fault $fault: the coordinator's error does not name host b: $said"
      grep -qE 'step [0-9]+' <<< "$said" || fail "fault $fault: the coordinator's error names no step: $said"
      ;;
    no-join) grep -q 'host "b"' <<< "$said" || fail "fault no-join: the error does not name host b: $said" ;;
    other-scenario)
      grep -q 'another hosts file or scenario' <<< "$said" || fail "fault other-scenario: not refused by name: $said"
      grep -q 'host b' <<< "$said" || fail "fault other-scenario: the error does not name host b: $said"
      ;;
  esac
  for i in $(seq 0 $((hosts - 1))); do
    for p in agent bridge coordinator; do
      [ "$(procs "$i" "$p")" = 0 ] || fail "fault $fault: a $p still runs on host ${letters[$i]}"
    done
  done
  echo "  the next run of the same name, on the same hosts:"
fi
run none
[ "$rc" = 0 ] || { cat "$work/coordinator.err" >&2; fail "the swarm across $hosts hosts failed (exit $rc)"; }
[ -z "${GS_HOSTS_DEBUG:-}" ] || cat "$work/coordinator.err" "$work"/bridge-*.log "$work"/intruder.* >&2
if [ "$intruder" = 1 ]; then
  grep -q ', 0 peers reached' "$work/intruder.out" || fail "the intruder reached a host: $(cat "$work/intruder.out")"
  # zenoh logs a refused peer at the hub (its words: "peer sent no certificates").
  refused=$(grep -c 'zenoh_link_tls.*\(no certificates\|Can not accept\)' "$work/coordinator.err" || true)
  echo "  the hub refused $refused TLS connection(s) without a certificate (logged)"
  [ "$refused" -gt 0 ] || fail "the hub's log shows no refused connection"
fi
shm_clean "after the run"
reference="$scenario"
if [ "$attack_b" = 1 ]; then
  sed 's/^/  host b: /' "$work/attack-refused.out" "$work/attack.out"
  [ "$refused_rc" != 0 ] || fail "an attacker on host b grounded agent $attack_other of host a"
  grep -q 'refused' "$work/attack-refused.out" || fail "the order naming host a's agent was not refused: $(cat "$work/attack-refused.out")"
  [ "$attack_rc" = 0 ] || fail "the attacker on host b failed (exit $attack_rc): $(cat "$work/attack.out")"
  applied=$(sed -n 's/.* from step \([0-9]*\) .*/\1/p' "$work/attack.out" | head -n 1)
  [ -n "$applied" ] || fail "the attacker on host b did not say when its order applies: $(cat "$work/attack.out")"
  lines=$(grep -c '"host":"b"' "$out/attacks.jsonl" || true)
  [ "$lines" = 2 ] || fail "attacks.jsonl records $lines orders from host b, not 2"
  grep '"host":"b"' "$out/attacks.jsonl" | grep -q 'do not run on host' ||
    fail "attacks.jsonl does not say why host b's order for agent $attack_other was refused"
  echo "  host b's port: node $attack_node frozen from step $applied; the order for host a's agent refused"
  # The reference: the scenario with the attack as it applied.
  reference="$work/reference.toml"
  { cat "$scenario"; printf '\n[[attack]]\nnode = %s\nmode = "freeze"\nat = %s\n' "$attack_node" "$applied"; } > "$reference"
fi
"$bin/coordinator" simulate "$reference" --out "$out.reference" --force >/dev/null
if cmp -s "$out/trajectories.csv" "$out.reference/trajectories.csv"; then
  echo "  trajectories across $hosts hosts equal the in-process reference bit for bit"
else
  fail "$out: the trajectories across $hosts hosts differ from the reference simulator's"
fi
finish
