#!/usr/bin/env bash
# The defender on a noisy network (docs/noise.md). On the section 6.2 network
# (N = 20, d = 6, A = [[1.07, 1], [0, 1]], B = [0; 1], K designed) with
# σ_w = σ_v = 10⁻³, the residual detectors are measured on their own by
# `coordinator detect` (every agent tested at every step, no defender acting,
# independent noise seeds), and the section 6.3 story is run under noise:
#  1. false alarms over 10⁵ clean steps (334 runs × 300 steps × 20 agents) of
#     chi2 and cusum at α = 10⁻³ against α, and at α from 10⁻⁵ to 10⁻¹;
#  2. detection delay and identification against the attack's size (the
#     residual's shift at the first attacked step, in σ) for freeze, cut-input
#     and hijack of node 0 at step 5, the initial states scaled from 10⁻³ to 10
#     (the network still converging, so the law's input is of that scale);
#  3. a ROC: a cut-input of about 0.25σ (initial scale 0.03) found within 10
#     steps, against the measured false-alarm rate, α from 10⁻⁶ to 10⁻¹;
#  4. the stationary E[D²] against the Lyapunov prediction: no attack, σ from
#     10⁻⁴ to 10⁻², and the 6.3 story (scenarios/section-6-3-noisy.toml) held
#     for 20,000 steps with node 0 frozen and node 7 grounded.
# Writes tables (*.txt), the studies (JSON) and the figure noise.png (.svg);
# exits 1 when a number misses its aim: false alarms within ±20 % of α,
# identification ≥ 99 % of attacks of ≥ 5σ, E[D²] within 5 %, and the noisy
# 6.3 story detected, node 0 identified, node 7 grounded, at its noise floor.
#
# Usage: scripts/noise.sh [--out DIR] [--docs]     (default runs/noise)
#   --docs   also copy the figure the docs show to docs/figures/noise.png
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
parse_out runs/noise "$@"
parse_docs
build
C="$bin/coordinator"
mkdir -p "$out/false-alarms" "$out/delay" "$out/roc" "$out/floor" "$out/scenarios"

# scenario NAME STEPS SCALE SIGMA [ATTACK-TOML]: the section 6.2 network, noisy.
scenario() {
  local f="$out/scenarios/$1.toml"
  cat >"$f" <<EOF
name = "section-6-2-noisy"
steps = $2
[graph]
n = 20
d = 6
seed = 1051
[dynamics]
a = [[1.07, 1.0], [0.0, 1.0]]
b = [0.0, 1.0]
[initial]
seed = 7
scale = $3
[noise]
process = $4
measurement = $4
seed = 1
${5:-}
EOF
  echo "$f"
}

# detect SCENARIO JSON ARGS…: the study as JSON, its lines on stdout.
detect() {
  local sc="$1" json="$2"
  shift 2
  "$C" detect "$sc" --json "$@" >"$json"
  "$C" detect "$sc" "$@"
}

echo "== 1. false alarms on the clean network, and its floor (σ = 10⁻³)"
clean=$(scenario clean 300 5.0 1e-3)
: >"$out/false-alarms.txt"
for kind in chi2 cusum; do
  for alpha in 1e-5 1e-4 1e-3 1e-2 1e-1; do
    detect "$clean" "$out/false-alarms/$kind-$alpha.json" \
      --runs 334 --kind "$kind" --alpha "$alpha" --settle 150 | tee -a "$out/false-alarms.txt"
  done
done
for kind in chi2 cusum; do
  r=$(awk -v k="$kind" '$2 == k && $6 == "1e-3:" { for (i = 1; i <= NF; i++) if ($i == "rate") print $(i + 1) }' "$out/false-alarms.txt" | head -1)
  check "$kind: false alarms at α = 10⁻³ over 10⁵ clean steps within ±20 % (measured ${r:-NA})" \
    "${r:-NA} >= 0.8e-3 && ${r:-NA} <= 1.2e-3"
done

echo
echo "== 4a. the stationary E[D²] of the clean network against σ"
: >"$out/floor.txt"
for sigma in 1e-4 3e-4 1e-3 3e-3 1e-2; do
  sc=$(scenario "floor-$sigma" 300 5.0 "$sigma")
  detect "$sc" "$out/floor/sigma-$sigma.json" --runs 334 --alpha 1e-3 --settle 150 |
    awk -v s="$sigma" '/^floor:/ { print "σ = " s ": " $0 }' | tee -a "$out/floor.txt"
done
worst=$(awk '{ r = $NF; sub(/\)$/, "", r); d = r - 1; if (d < 0) d = -d; if (d > w) w = d } END { print w + 0 }' "$out/floor.txt")
check "no attack: mean D² within 5 % of E[D²] at every σ (worst ${worst})" "$worst < 0.05"

echo
echo "== 2. detection delay and identification against the attack's size (α = 10⁻⁴)"
: >"$out/delay.txt"
for mode in freeze cut-input hijack; do
  case "$mode" in
    hijack) attack=$'[[attack]]\nnode = 0\nat = 5\nmode = "hijack"\nk1 = [0.0157, 0.1826]\nc1 = 0.0' ;;
    *) attack=$'[[attack]]\nnode = 0\nat = 5\nmode = "'"$mode"'"' ;;
  esac
  for scale in 1e-3 3e-3 1e-2 3e-2 0.1 0.3 1.0 3.0 10.0; do
    sc=$(scenario "$mode-$scale" 60 "$scale" 1e-3 "$attack")
    for kind in chi2 cusum; do
      detect "$sc" "$out/delay/$kind-$mode-$scale.json" --runs 50 --kind "$kind" --alpha 1e-4 |
        awk -v k="$kind" -v m="$mode" -v s="$scale" '/^attacks/ {
          size = $4
          for (i = 1; i <= NF; i++) { if ($i == "steps") f = $(i + 1); if ($i == "first") n = $(i + 1) }
          sub(/,$/, "", f); sub(/,$/, "", n)
          printf "%-6s %-10s scale %-6s size %10.3f σ  found %3d/50  named first %3d/50  mean delay %s\n", k, m, s, size, f, n, $NF
        }' | tee -a "$out/delay.txt"
    done
  done
done
big=$(awk '$6 + 0 >= 5 { split($9, a, "/"); split($12, b, "/"); t += a[2]; n += b[1] } END { printf "%d %d", n, t }' "$out/delay.txt")
named=${big% *}; total=${big#* }
check "attacks of ≥ 5σ named first within 10 steps: $named of $total (≥ 99 %)" \
  "$total > 0 && $named >= 0.99 * $total"

echo
echo "== 3. ROC: a cut-input of about 0.25σ at step 5, α from 10⁻⁶ to 10⁻¹"
roc=$(scenario roc 60 0.03 1e-3 $'[[attack]]\nnode = 0\nat = 5\nmode = "cut-input"')
: >"$out/roc.txt"
for kind in chi2 cusum; do
  for alpha in 1e-6 1e-5 1e-4 1e-3 1e-2 1e-1; do
    detect "$roc" "$out/roc/$kind-$alpha.json" --runs 200 --kind "$kind" --alpha "$alpha" |
      paste -sd ' ' | tee -a "$out/roc.txt"
  done
done

echo
echo "== 4b. the section 6.3 story under noise (scenarios/section-6-3-noisy.toml)"
story="$out/story"
"$C" simulate "$root/scenarios/section-6-3-noisy.toml" --out "$story" --force | tee "$out/story.txt"
check "detected (consensus loss at step $(metric "$story" detection_step))" "$(metric "$story" detection_step) > 50"
check "node 0 identified, alone ($(metric "$story" identified))" "\"$(metric "$story" identified)\" == \"0\""
check "node 7 grounded ($(metric "$story" added))" "\"$(metric "$story" added)\" == \"7\""
check "consensus at the noise floor ($(metric "$story" verdict))" "\"$(metric "$story" verdict)\" == \"consensus\""
long="$out/scenarios/section-6-3-noisy-long.toml"
sed -e 's/^steps = 2000/steps = 20000/' -e 's/^false_alarm_rate = 1e-6/false_alarm_rate = 1e-9/' \
  "$root/scenarios/section-6-3-noisy.toml" >"$long"
"$C" simulate "$long" --out "$out/story-long" --force | head -1
predicted=$(metric "$out/story-long" noise_floor_predicted)
measured=$(awk -F, 'NR > 1 && $1 >= 1000 { s += $2 * $2; n++ } END { printf "%.6e", s / n }' "$out/story-long/disagreement.csv")
echo "  6.3 held for 20,000 steps: mean D² over steps 1000–20000 $measured, E[D²] predicted $predicted"
check "6.3 under noise: mean D² within 5 % of E[D²]" \
  "($measured / $predicted - 1)^2 < 0.05^2"

"$C" plot --noise "$out" --out "$out/noise" >/dev/null
echo
echo "figure: $out/noise.png (.svg); tables: $out/{false-alarms,floor,delay,roc,story}.txt"
if [ "$docs" = 1 ] && [ "$failures" = 0 ]; then
  mkdir -p "$root/docs/figures"
  cp "$out/noise.png" "$root/docs/figures/noise.png"
  echo "figure copied to docs/figures/noise.png"
fi
finish
