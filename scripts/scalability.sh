#!/usr/bin/env bash
# The paper's section 6.1, lack of scalability over grounding, as real swarms: a
# platoon of double integrators (A = [[1, 1], [0, 1]], B = [0; 1],
# K = [0.0157, 0.1826]) on random 6-regular graphs of N = 20 and N = 100,
# leaderless, or grounded by an independent lead vehicle (node 0 hijacked with
# K1 = K, c1 = 1); vehicle 5 accelerates during steps 10–20. Four runs.
# Prints the 2 % settling time of each run, the predicted spectral radii and the
# settling of the slowest mode they imply, writes figure 2 (velocity deviations,
# four panels) and exits 1 when the runs do not behave as the paper says: the
# leaderless network absorbs the disturbance alike at both sizes, the grounded
# one far more slowly, and more slowly still when larger.
#
# Usage: scripts/scalability.sh [--out DIR]     (default runs/section-6-1)
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/section-6-1 "$@"
[ ${#rest[@]} -eq 0 ] || { echo "$script: unknown argument: ${rest[0]} (see --help)" >&2; exit 2; }
build

runs=(leaderless-20 grounded-20 leaderless-100 grounded-100)
for r in "${runs[@]}"; do
  echo "== run $r (scenarios/section-6-1-$r.toml)"
  swarm "$root/scenarios/section-6-1-$r.toml" "$out/$r"
done

echo
echo "  run              settling x2 (2 %)   ρ after the disturbance     slowest mode ⌈ln 0.02/ln ρ⌉   independent check"
declare -A check_value=([leaderless-20]=41 [leaderless-100]=41 [grounded-20]=172 [grounded-100]=987)
for r in "${runs[@]}"; do
  rate_key=rate_last
  printf '  %-16s %-19s %-27s %-29s ≈ %s\n' "$r" "$(metric "$out/$r" settling_x2) steps" \
    "$(printf '%.5f (measured %.5f)' "$(metric "$out/$r" "${rate_key}_predicted")" "$(metric "$out/$r" "${rate_key}_measured")")" \
    "$(metric "$out/$r" settling_slowest_mode) steps" "${check_value[$r]}"
done
echo "  (settling: from step 10 until every follower's velocity deviation from the leader — the mean when"
echo "   leaderless — stays within 2 % of its peak, measured to the final state)"
echo

s() { metric "$out/$1" settling_x2; }
check "leaderless: alike at both sizes (within 25 %)" \
  "$(s leaderless-100) < 1.25 * $(s leaderless-20) && $(s leaderless-20) < 1.25 * $(s leaderless-100)"
check "grounded N = 20 settles at least 2× slower than leaderless" "$(s grounded-20) > 2 * $(s leaderless-20)"
check "grounded N = 100 settles slower than grounded N = 20" "$(s grounded-100) > $(s grounded-20)"
check "the slowest grounded mode is slower for N = 100 (the grounded eigenratio shrinks)" \
  "$(metric "$out/grounded-100" settling_slowest_mode) > 2 * $(metric "$out/grounded-20" settling_slowest_mode)"
check "lead vehicle identified (node 0) in both grounded runs" \
  "\"$(metric "$out/grounded-20" attacked)\" == \"0\" && \"$(metric "$out/grounded-100" identified)\" ~ /(^|,)0(,|$)/"
for r in "${runs[@]}"; do
  rate_key=rate_last
  p=$(metric "$out/$r" "${rate_key}_predicted"); m=$(metric "$out/$r" "${rate_key}_measured")
  check "$r: D decays at the predicted ρ, within 1e-3" "$m < 1 && ($m - $p)^2 < (0.001)^2"
done

"$bin/coordinator" plot "$out/leaderless-20" "$out/grounded-20" "$out/leaderless-100" "$out/grounded-100" \
  --out "$out/figure-2" --component 2 \
  --label "N = 20, nongrounded (leaderless)" --label "N = 20, grounded (leader-following)" \
  --label "N = 100, nongrounded (leaderless)" --label "N = 100, grounded (leader-following)" \
  --title "Section 6.1: velocity deviation after one vehicle accelerates (steps 10–20)" >/dev/null
echo
echo "figure 2: $out/figure-2.png (.svg; D(k) of all four in figure-2-disagreement.png)"
echo "files: $out/{leaderless,grounded}-{20,100}/ (report.md, states.png, disagreement.png, network.png, summary.json)"
finish
