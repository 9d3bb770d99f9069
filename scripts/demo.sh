#!/usr/bin/env bash
# The main job, end to end: the paper's section 6.3 story on the section 6.2
# network (N = 20, d = 6, A = [[1.07, 1], [0, 1]], B = [0; 1]):
#   1. the analysis — the designed leaderless gain; grounding node 0 destroys
#      consensusability (δ̄ < M(A) < δ); the greedy countermeasure restores it;
#   2. the swarm — 20 agent processes over iceoryx2 in lockstep; an attacker
#      process grounds node 0 (holds it at 0) at step 50; the coordinator, told nothing, detects
#      the loss, identifies node 0, grounds one more node and the network settles
#      at the predicted rate — checked bit for bit against the in-process reference.
# Builds what it needs; writes its files under --out.
#
# Usage: scripts/demo.sh [--out DIR]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="runs/demo"
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done

cargo build --release --quiet --workspace --manifest-path "$root/Cargo.toml"
bin="${CARGO_TARGET_DIR:-$root/target}/release"
mkdir -p "$out"

echo "== analysis (topology)"
"$bin/topology" generate --n 20 --d 6 --seed 1051 -o "$out/graph.json" >/dev/null
"$bin/topology" analyze --graph "$out/graph.json" --ground 0 --a "1.07,1;0,1" --b "0;1" --json >"$out/analysis.json"
"$bin/topology" analyze --graph "$out/graph.json" --ground 0 --a "1.07,1;0,1" --b "0;1" | tee "$out/analysis.txt"
grep -q '"grounded_consensusable": false' "$out/analysis.json" ||
  { echo "demo.sh: expected grounding node 0 to destroy consensusability" >&2; exit 1; }
grep -q '"added": \[\]' "$out/analysis.json" &&
  { echo "demo.sh: expected the countermeasure to ground more nodes" >&2; exit 1; }

echo
echo "== swarm: attack, detection, identification, countermeasure (the embedded default scenario, scenarios/section-6-3.toml)"
# The script owns its output folder: last time's run there is replaced.
"$bin/coordinator" run --out "$out/swarm" --force
"$bin/coordinator" simulate --out "$out/reference" --force >/dev/null
if cmp -s "$out/swarm/trajectories.csv" "$out/reference/trajectories.csv"; then
  echo "multi-process trajectories equal the in-process reference bit for bit"
else
  echo "demo.sh: the swarm's trajectories differ from the reference" >&2
  exit 1
fi
grep -q '"recovered": true' "$out/swarm/summary.json" ||
  { echo "demo.sh: expected the countermeasure to regain leader-following convergence" >&2; exit 1; }
"$bin/coordinator" plot "$out/swarm" >/dev/null
echo
echo "figures: $out/swarm/disagreement.png (D(k), events marked), $out/swarm/states.png, $out/swarm/network.png (.svg too)"
echo "report:  $out/swarm/report.md; analysis: $out/analysis.txt"
