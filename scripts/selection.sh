#!/usr/bin/env bash
# Which nodes to ground (docs/selection.md). Over random 6-regular graphs of
# N = 20 and 50 nodes (100 seeds each) grounded at node 0, with A's
# instability M(A) swept from just above δ̄({0}) to just below the leaderless
# δ (5 places), `topology selection` counts the nodes each strategy adds until
# δ̄ > M(A) — greedy (Lemma 3), degree, random — against the fewest (exact:
# branch and bound, or a proven lower bound where its budget runs out) and the
# paper's worst case (N − 3), and compares λ̄1 at exact's count. Writes the
# study (selection.json), its table (selection.txt) and the figure
# selection.png (.svg); exits 1 when a strategy beats exact or needs more than
# the worst case.
#
# Usage: scripts/selection.sh [--out DIR] [--seeds N] [--docs]   (default runs/selection)
#   --seeds N  graphs per size (default 100)
#   --docs     also copy the figure the docs show to docs/figures/selection.png
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/selection "$@"
docs=0
seeds=100
set -- "${rest[@]+"${rest[@]}"}"
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs=1; shift ;;
    --seeds)
      [ $# -ge 2 ] || { echo "$script: --seeds needs a number" >&2; exit 2; }
      seeds="$2"; shift 2 ;;
    *) echo "$script: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done
build

echo "== the study: N = 20 and 50, d = 6, $seeds graphs each, 5 targets"
"$bin/topology" selection --n 20,50 --d 6 --seeds "$seeds" -o "$out/selection.json" \
  | tee "$out/selection.txt"
"$bin/coordinator" plot --selection "$out/selection.json" --out "$out/selection" >/dev/null

# The checks, from the study itself.
python3 - "$out/selection.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
bad, cases, known, greedy_opt, greedy_known = [], 0, 0, 0, 0
for c in s["cases"]:
    cases += 1
    picks = {p["strategy"]: p for p in c["picks"]}
    e = picks["exact"]["needed"]
    low = e if e is not None else c.get("exact_at_least")
    for name, p in picks.items():
        n = p["needed"]
        if n is None:
            if name != "exact":
                bad.append(f"{name} never reached the target: {c}")
            continue
        if low is not None and n < low:
            bad.append(f"{name} needs {n} < exact's {low}: N {c['n']} seed {c['seed']} at {c['fraction']}")
        if n > max(c["worst_case"], 1):
            bad.append(f"{name} needs {n} > the worst case {c['worst_case']}")
    if e is not None:
        known += 1
        greedy_known += 1
        greedy_opt += picks["greedy"]["needed"] == e
for b in bad[:10]:
    print("  FAIL:", b)
print(f"  exact's count proven in {known} of {cases} cases; greedy optimal in {greedy_opt} of {greedy_known}")
sys.exit(1 if bad else 0)
PY
echo "  ok: no strategy beats exact, none needs more than the worst case"

if [ "$docs" = 1 ]; then
  mkdir -p "$root/docs/figures"
  cp "$out/selection.png" "$root/docs/figures/selection.png"
  echo "docs/figures/selection.png updated"
fi
echo
echo "figure: $out/selection.png (.svg); table: $out/selection.txt; study: $out/selection.json"
