#!/usr/bin/env bash
# The swarm across two emulated hosts (network namespaces with private
# /dev/shm, as scripts/hosts.sh makes them; needs root) against the same swarm
# on one host, run for run: for each N, ROUNDS pairs of `coordinator bench
# --hosts` (agents 0..N/2-1 on host a with the coordinator, the rest on host
# b) and `coordinator bench` on host a alone. Prints per run steps/s, the
# step's p50 and p99, and for the two hosts the frames and bytes per step
# each way, each bridge's CPU (its share of one core over the steps), and
# where a step waits: the hub from its tick sent to host b's states received,
# host b from the tick received to its agents' states sent (the difference is
# the network both ways).
#
#   scripts/bench-hosts.sh [--n 20,100,200] [--steps 2000] [--rounds 3] [--rate R] [--blocking | --spin-us US] [--tls] [--json]
#
#   --rate R   pace the clock (e.g. 50: what the bridges cost a paced swarm)
#   --blocking nothing spins (agents, coordinator and bridges block at once)
#   --spin-us US  the spin budget of every wait, in both runs (default: the runtime's)
#   --tls      TLS with mutual certificates between the hosts
#   --json     one JSON object per run on stdout instead of the table
#
# Set GROUNDING_SWARM_BIN_DIR to use already built binaries instead of building.
set -euo pipefail
source "$(dirname "$0")/lib.sh"
source "$(dirname "$0")/lib-hosts.sh"

sizes=20,100,200
steps=2000
rounds=3
rate=()
proto=tcp
runtime=()
as_json=0
while [ $# -gt 0 ]; do
  case "$1" in
    --n) sizes="${2:?--n needs sizes}"; shift 2 ;;
    --steps) steps="${2:?--steps needs a number}"; shift 2 ;;
    --rounds) rounds="${2:?--rounds needs a number}"; shift 2 ;;
    --rate) rate=(--rate "${2:?--rate needs steps per second}"); shift 2 ;;
    --blocking) runtime=(--blocking); shift ;;
    --spin-us) runtime=(--spin-us "${2:?--spin-us needs microseconds}"); shift 2 ;;
    --tls) proto=tls; shift ;;
    --json) as_json=1; shift ;;
    -h|--help) sed -n '2,/^set -/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "$script: unknown argument $1" >&2; exit 2 ;;
  esac
done
IFS=',' read -r -a ns <<< "$sizes"
for n in "${ns[@]}"; do
  [[ "$n" =~ ^[0-9]+$ ]] && [ "$n" -ge 4 ] || { echo "$script: --n $sizes: sizes of 4 agents or more" >&2; exit 2; }
done
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "$script: --rounds $rounds: a positive number" >&2; exit 2; }
command -v jq >/dev/null || { echo "$script: needs jq" >&2; exit 2; }
need_root

build
hosts=2
hosts_up
tlsargs=()
tlsenv=()
if [ "$proto" = tls ]; then
  "$root/scripts/tls-credentials.sh" "$work/tls" a b >/dev/null
  tlsargs=(--tls-dir "$work/tls")
  tlsenv=(GROUNDING_SWARM_TLS_DIR="$work/tls")
fi

# two N ROUND: the swarm across the hosts; its row (with both bridges'
# figures) to $work/two-N-ROUND.json.
two() {
  local n="$1" r="$2" scenario="$work/bench$1.toml" file="$work/hosts$1.toml" b rc=0
  host 1 "$bin/bridge" "$scenario" --hosts "$file" --host b --agent-bin "$bin/agent" \
    --stats "$work/b.json" "${tlsargs[@]}" > "$work/b.log" 2>&1 &
  b=$!
  pids=("$b")
  host 0 env GROUNDING_SWARM_BRIDGE="$bin/bridge" "${tlsenv[@]}" \
    "$bin/coordinator" bench --n "$n" --steps "$steps" --hosts "$file" "${rate[@]}" "${runtime[@]}" \
    --json --agent-bin "$bin/agent" > "$work/two.json" 2> "$work/two.err" || rc=$?
  wait "$b" || rc=$((rc + $?))
  pids=()
  if [ "$rc" != 0 ]; then
    cat "$work/two.err" "$work/b.log" >&2
    echo "$script: the run of N = $n across two hosts failed" >&2
    exit 1
  fi
  jq --slurpfile b "$work/b.json" '.[0] + {bridges: [.[0].bridge, $b[0]]} | del(.bridge)' \
    "$work/two.json" > "$work/two-$n-$r.json"
}

# one N ROUND: the same swarm on host a alone, to $work/one-N-ROUND.json.
one() {
  host 0 "$bin/coordinator" bench --n "$1" --steps "$steps" "${rate[@]}" "${runtime[@]}" --json \
    --agent-bin "$bin/agent" > "$work/one.json" 2> "$work/one.err" || {
    cat "$work/one.err" >&2; echo "$script: the run of N = $1 on one host failed" >&2; exit 1; }
  jq '.[0]' "$work/one.json" > "$work/one-$1-$2.json"
}

if [ "$as_json" = 0 ]; then
  echo "two emulated hosts over $proto (a: coordinator, hub bridge, agents 0..N/2-1; b: bridge, the rest)"
  echo "against one host; $steps steps per run${rate[*]:+, ${rate[*]}}${runtime[*]:+, ${runtime[*]}}; pairs alternate, run for run"
  printf '%5s %5s %-7s %9s %8s %8s %13s %15s %13s %13s\n' N round where "steps/s" "p50 µs" "p99 µs" \
    "frames/step" "bytes/step" "bridge CPU %" "answer µs"
  printf '%5s %5s %-7s %9s %8s %8s %13s %15s %13s %13s\n' "" "" "" "" "" "" "a→b b→a" "a→b b→a" "a b" "a b"
fi
for n in "${ns[@]}"; do
  "$bin/coordinator" bench --n "$n" --steps "$steps" --print-scenario > "$work/bench$n.toml"
  hosts_file "$work/hosts$n.toml" "$proto" "0-$((n / 2 - 1))" "$((n / 2))-$((n - 1))"
  for r in $(seq 1 "$rounds"); do
    two "$n" "$r"
    one "$n" "$r"
    if [ "$as_json" = 1 ]; then
      jq -c --arg r "$r" '{where: "2 hosts", round: ($r | tonumber)} + .' "$work/two-$n-$r.json"
      jq -c --arg r "$r" '{where: "1 host", round: ($r | tonumber)} + .' "$work/one-$n-$r.json"
      continue
    fi
    jq -r --arg r "$r" '
      . as $x | ($x.bridges[0]) as $a | ($x.bridges[1]) as $b |
      [$x.n, $r, "2 hosts", ($x.steps_per_s | round), $x.p50_us, $x.p99_us,
       ($a.frames_sent / $a.steps), ($b.frames_sent / $b.steps),
       ($a.bytes_sent / $a.steps | round), ($b.bytes_sent / $b.steps | round),
       (100 * $a.cpu_s / $a.seconds), (100 * $b.cpu_s / $b.seconds),
       $a.answer_mean_us, $b.answer_mean_us] |
      @sh "printf \"%5s %5s %-7s %9s %8.1f %8.1f %6.2f %6.2f %7s %7s %6.1f %6.1f %6.0f %6.0f\\n\" \(.)"' \
      "$work/two-$n-$r.json" | sh
    jq -r --arg r "$r" '
      [.n, $r, "1 host", (.steps_per_s | round), .p50_us, .p99_us] |
      @sh "printf \"%5s %5s %-7s %9s %8.1f %8.1f\\n\" \(.)"' "$work/one-$n-$r.json" | sh
  done
done
shm_clean "after the runs"
finish
