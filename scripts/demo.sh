#!/usr/bin/env bash
# The main job: the paper's section 6.2/6.3 story on its default network
# (N = 20, d = 6, A = [[1.07, 1], [0, 1]], B = [0; 1]), as far as the project
# builds it today — the analysis: the leaderless gain, grounding node 0 destroys
# consensusability (δ̄ < M(A) < δ), and the greedy countermeasure grounds one more
# node to restore it. Builds what it needs; writes its files under --out.
#
# Usage: scripts/demo.sh [--out DIR] [--seed S]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="runs/demo"
seed=1051
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out="${2:?--out needs a directory}"; shift 2 ;;
    --seed) seed="${2:?--seed needs a number}"; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "demo.sh: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done

cargo build --release --quiet -p topology --manifest-path "$root/Cargo.toml"
topology="${CARGO_TARGET_DIR:-$root/target}/release/topology"

mkdir -p "$out"
a="1.07,1;0,1"
b="0;1"
"$topology" generate --n 20 --d 6 --seed "$seed" -o "$out/graph.json" >/dev/null
"$topology" analyze --graph "$out/graph.json" --ground 0 --a "$a" --b "$b" --json >"$out/analysis.json"
"$topology" analyze --graph "$out/graph.json" --ground 0 --a "$a" --b "$b" | tee "$out/analysis.txt"

# The story must hold, or the demo fails: grounding breaks consensusability and
# the countermeasure restores it.
grep -q '"grounded_consensusable": false' "$out/analysis.json" ||
  { echo "demo.sh: expected grounding node 0 to destroy consensusability" >&2; exit 1; }
grep -q '"added": \[\]' "$out/analysis.json" &&
  { echo "demo.sh: expected the countermeasure to ground more nodes" >&2; exit 1; }
echo
echo "files: $out/graph.json $out/analysis.json $out/analysis.txt"
