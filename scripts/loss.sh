#!/usr/bin/env bash
# The paper's section 6.2, loss of consensusability over grounding, as a real
# swarm: N = 20 agents on a random 6-regular graph, A = [[1.07, 1], [0, 1]],
# B = [0; 1], K designed; consensus before step 40, node 0 grounded (frozen by the
# attacker process) at step 40, after which the states diverge.
# Prints δ, δ̄ and M(A) side by side with the paper's, the measured growth rate of
# the disagreement against the predicted ρ̄, and where the files went; exits 1
# when the run does not behave as the paper says.
#
# Usage: scripts/loss.sh [--out DIR]     (default runs/section-6-2)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/section-6-2 "$@"
[ ${#rest[@]} -eq 0 ] || { echo "$script: unknown argument: ${rest[0]} (see --help)" >&2; exit 2; }
build

echo "== section 6.2: consensus, then node 0 grounded at k = 40 (scenarios/section-6-2.toml)"
run="$out/run"
swarm "$root/scenarios/section-6-2.toml" "$run"

m() { metric "$run" "$1"; }
delta=$(m delta); delta_bar=$(m delta_bar); ma=$(m unstable_product)
predicted=$(m rate_grounded_predicted); measured=$(m rate_grounded_measured)
echo
echo "                                       paper   this run"
printf '  δ    (nongrounded)                   1.6935   %.6f\n' "$delta"
printf '  M(A) = ∏|λᵘ(A)|                      1.07     %.6f\n' "$ma"
printf '  δ̄    (node 0 grounded)               1.0596   %.6f\n' "$delta_bar"
printf '  ρ̄    growth of D after grounding     –        %.5f measured, %.5f predicted\n' "$measured" "$predicted"
echo "  (the paper's random graph is not published: δ and δ̄ are this graph's)"
echo
check "δ̄ < M(A) < δ: consensusable before, not after (the paper's ordering)" "$delta_bar < $ma && $ma < $delta"
check "node 0 identified at step 41" "\"$(m identified)\" == \"0\" && $(m identified_step) == 41"
check "consensus before the grounding: D(40) < 1e-2" "$(m d_attack) < 1e-2"
check "diverging after it: D grows, predicted ρ̄ > 1 and measured > 1" "$predicted > 1 && $measured > 1 && $(m final_disagreement) > 100 * $(m d_attack)"
check "measured growth within 1e-3 of the predicted ρ̄" "($measured - $predicted)^2 < (0.001)^2"
echo
echo "files: $run/ (report.md, states.png, disagreement.png, network.png, .svg, trajectories.csv, summary.json)"
finish
