#!/usr/bin/env bash
# The paper's section 6.3, countermeasure through grounding more nodes, as real
# swarms: the section 6.2 network, node 0 grounded (held at 0) by the attacker at
# k = 50 — consensusability lost, the states diverge — then
#   A. at k = 150 the defender grounds one more well-chosen node (greedy, Lemma 3);
#   B. at k = 150 it grounds two more: consensus regained faster;
#   C. the coordinator detects, identifies and chooses by itself (ground-more on
#      its own alarm), printing the detection step and the chosen nodes;
#   D. a contrast: C with node 0 frozen at its own state x_0(50) instead, which
#      holds the followers apart — consensusable again, but no consensus.
# Prints λ̄1 and δ̄ after each countermeasure beside the paper's, the measured
# rates against the predicted spectral radii, writes figure 4 (A above B) and
# exits 1 when the runs do not behave as the paper says.
#
# Usage: scripts/countermeasure.sh [--out DIR]     (default runs/section-6-3)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/section-6-3 "$@"
[ ${#rest[@]} -eq 0 ] || { echo "$script: unknown argument: ${rest[0]} (see --help)" >&2; exit 2; }
build

for r in one-more two-more; do
  echo "== run $r: node 0 grounded (held at 0) at k = 50, $r grounded at k = 150 (scenarios/section-6-3-$r.toml)"
  swarm "$root/scenarios/section-6-3-$r.toml" "$out/$r"
done
echo "== run auto: the coordinator decides (scenarios/section-6-3.toml)"
swarm "$root/scenarios/section-6-3.toml" "$out/auto"
echo "== run held: as auto, node 0 frozen at its own state (scenarios/section-6-3-held.toml)"
swarm "$root/scenarios/section-6-3-held.toml" "$out/held"

echo
echo "  (paper's value in brackets)    one more             two more             auto"
row() { # LABEL KEY FORMAT PAPER-ONE PAPER-TWO PAPER-AUTO
  local label="$1" key="$2" fmt="$3" cell
  shift 3
  printf '  %s' "$label"
  for r in one-more two-more auto; do
    cell="$(printf "$fmt" "$(metric "$out/$r" "$key")" 2>/dev/null || echo NA)"
    [ "$1" = "" ] || cell="$cell ($1)"
    printf ' %-20s' "$cell"
    shift
  done
  echo
}
row "grounded set after          " countermeasure_nodes %s "" "" ""
row "countermeasure step         " countermeasure_step %s 150 150 ""
row "λ̄1 after the countermeasure " lambda_bar1_after %.6f 0.5654 0.7026 0.5654
row "δ̄  after the countermeasure " delta_bar_after %.6f 1.1266 "" 1.1266
row "rate of D after, predicted  " rate_countermeasure_predicted %.5f "" "" ""
row "rate of D after, measured   " rate_countermeasure_measured %.5f "" "" ""
row "2 % settling after it, steps" settling_x1 %s "" "" ""
echo "  M(A) = $(printf %.6f "$(metric "$out/auto" unstable_product)"); the paper's graph is not published: λ̄1 and δ̄ are this graph's"
echo

for r in one-more two-more auto; do
  m() { metric "$out/$r" "$1"; }
  check "$r: node 0 identified at step 51" "\"$(m identified)\" == \"0\" && $(m identified_step) == 51"
  check "$r: consensus lost after the grounding (alarm after k = 50)" "$(m detection_step) > 50 && $(m rate_grounded_predicted) > 1"
  check "$r: consensusable again, M(A) < δ̄ after" "$(m unstable_product) < $(m delta_bar_after)"
  check "$r: recovered, decaying at the predicted rate (within 1e-3)" \
    "\"$(m recovered)\" == \"true\" && ($(m rate_countermeasure_measured) - $(m rate_countermeasure_predicted))^2 < (0.001)^2"
  check "$r: the whole network agrees again (verdict consensus)" "\"$(m verdict)\" == \"consensus\""
done
check "one-more grounds one node at k = 150, two-more two" \
  "$(metric "$out/one-more" countermeasure_step) == 150 && \"$(metric "$out/one-more" added)\" ~ /^[0-9]+$/ && \"$(metric "$out/two-more" added)\" ~ /^[0-9]+,[0-9]+$/"
check "the divergence before k = 150 is real: D(150) > 10 · D(50)" \
  "$(metric "$out/one-more" d_countermeasure) > 10 * $(metric "$out/one-more" d_attack)"
check "two more converge faster than one: larger λ̄1, smaller rate, shorter settling" \
  "$(metric "$out/two-more" lambda_bar1_after) > $(metric "$out/one-more" lambda_bar1_after) && $(metric "$out/two-more" rate_countermeasure_measured) < $(metric "$out/one-more" rate_countermeasure_measured) && $(metric "$out/two-more" settling_x1) < $(metric "$out/one-more" settling_x1)"
check "auto acts on its own alarm, at the detection step" \
  "$(metric "$out/auto" countermeasure_step) == $(metric "$out/auto" detection_step)"
echo "  auto: alarm at step $(metric "$out/auto" detection_step), identified node $(metric "$out/auto" identified), chose node(s) $(metric "$out/auto" added) to ground"
check "held: consensusable again and decaying at the predicted rate, yet held apart (verdict held, D settles far above D at the alarm)" \
  "$(metric "$out/held" unstable_product) < $(metric "$out/held" delta_bar_after) && ($(metric "$out/held" rate_countermeasure_measured) - $(metric "$out/held" rate_countermeasure_predicted))^2 < (0.005 * $(metric "$out/held" rate_countermeasure_predicted))^2 && \"$(metric "$out/held" verdict)\" == \"held\" && $(metric "$out/held" held_disagreement) > 1"

"$bin/coordinator" plot "$out/one-more" "$out/two-more" --out "$out/figure-4" --component 1 \
  --label "one more node grounded at k = 150" --label "two more nodes grounded at k = 150" \
  --title "Section 6.3: consensusability lost at k = 50, regained after k = 150" >/dev/null
echo
echo "figure 4: $out/figure-4.png (.svg; D(k) of both in figure-4-disagreement.png)"
echo "held contrast: $out/held/disagreement.png (D settles at $(metric "$out/held" held_disagreement))"
echo "files: $out/{one-more,two-more,auto,held}/ (report.md, states.png, disagreement.png, network.png, summary.json, trajectories.csv)"
finish
