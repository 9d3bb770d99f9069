#!/usr/bin/env bash
# The paper's figure 5: the eigenratio of 4-regular random graphs against N,
# nongrounded (r = λ2/λN) and grounded (r̄ = λ̄1/λ̄max, median and worst over the
# grounded node), medians over seeds, with Lemma 1's bound λ̄1 ≤ d/(N − 1) and
# the Friedman limit of r. N from 10 to 2,000 by default; --large goes to
# 100,000 (sparse extreme-eigenvalue path, fewer seeds and grounded nodes).
# A progress bar on stderr while it runs, when stderr is a terminal.
# Prints the table, writes figure 5 and exits 1 when the numbers do not behave as
# the paper says: r bounded away from zero (near its limit), r̄ → 0 like 1/N.
#
# Usage: scripts/eigenratio.sh [--out DIR] [--large]     (default runs/figure-5)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/figure-5 "$@"
sizes="10,20,50,100,200,500,1000,2000"
seeds=20
nodes=32
for a in "${rest[@]+"${rest[@]}"}"; do
  case "$a" in
    --large) sizes="$sizes,5000,10000,20000,50000,100000"; seeds=5; nodes=8 ;;
    *) echo "$script: unknown argument: $a (see --help)" >&2; exit 2 ;;
  esac
done
build

echo "== figure 5: d = 4, N = $sizes, $seeds seeds, $nodes grounded nodes per graph"
"$bin/topology" sweep --d 4 --n "$sizes" --seeds "$seeds" --nodes "$nodes" -o "$out/sweep.json" |
  tee "$out/sweep.txt"
# Rows: N λ2 r λ̄1 d/(N-1) r̄ r̄worst N·r̄ (the table's columns).
rows() { awk '$1 ~ /^[0-9]+$/' "$out/sweep.txt"; }
last_r=$(rows | tail -1 | awk '{ print $3 }')
echo
check "λ̄1 ≤ d/(N − 1) at every N (Lemma 1)" "$(rows | awk '$4 > $5 { bad++ } END { print bad + 0 }') == 0"
check "median r never rises with N" "$(rows | awk 'NR > 1 && $3 > prev + 1e-9 { bad++ } { prev = $3 } END { print bad + 0 }') == 0"
check "median r at the largest N within 2 % of its limit 0.0718 (bounded away from 0)" \
  "($last_r - 0.0718)^2 < (0.02 * 0.0718)^2"
check "grounded: N·r̄ between 0.3 and 0.45 for N ≥ 100 (r̄ ≈ 0.35/N → 0)" \
  "$(rows | awk '$1 >= 100 && ($8 < 0.3 || $8 > 0.45) { bad++ } END { print bad + 0 }') == 0"
check "the worst grounded node is no better than the median one" \
  "$(rows | awk '$7 > $6 + 1e-12 { bad++ } END { print bad + 0 }') == 0"

"$bin/coordinator" plot --sweep "$out/sweep.json" --out "$out/figure-5" >/dev/null
echo
echo "figure 5: $out/figure-5.png (.svg); data: $out/sweep.json, $out/sweep.txt"
finish
