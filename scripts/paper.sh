#!/usr/bin/env bash
# Every experiment of the paper's section 6 and figure 5, one after the other:
# scalability.sh (6.1), loss.sh (6.2), countermeasure.sh (6.3) and eigenratio.sh
# (figure 5), each into its own directory under --out. With --docs, also copies
# the figures the README shows into docs/figures/. Exits 1 when any run does
# not behave as the paper says.
#
# Usage: scripts/paper.sh [--out DIR] [--docs]     (default runs/paper)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/paper "$@"
parse_docs
build
export GROUNDING_SWARM_BIN_DIR="$bin"

status=0
"$root/scripts/scalability.sh" --out "$out/section-6-1" || status=1
"$root/scripts/loss.sh" --out "$out/section-6-2" || status=1
"$root/scripts/countermeasure.sh" --out "$out/section-6-3" || status=1
"$root/scripts/eigenratio.sh" --out "$out/figure-5" || status=1

# The figures the README shows, as produced above.
figures=(
  section-6-1/figure-2 section-6-1/figure-2-disagreement
  section-6-2/run/states section-6-2/run/disagreement section-6-2/run/network
  section-6-3/figure-4 section-6-3/figure-4-disagreement
  section-6-3/auto/disagreement section-6-3/auto/network section-6-3/held/disagreement
  figure-5/figure-5
)
for f in "${figures[@]}"; do
  for ext in png svg; do
    [ -s "$out/$f.$ext" ] || { echo "$script: missing figure $out/$f.$ext" >&2; status=1; }
  done
done
if [ "$docs" = 1 ] && [ "$status" = 0 ]; then
  mkdir -p "$root/docs/figures"
  for f in "${figures[@]}"; do
    cp "$out/$f.png" "$root/docs/figures/$(echo "$f" | tr / -).png"
  done
  echo "figures copied to docs/figures/"
fi
echo
echo "all of section 6 and figure 5: $out/ ($( [ $status = 0 ] && echo "every check passed" || echo "some checks FAILED"))"
exit $status
