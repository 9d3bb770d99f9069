# Shared by the paper's scripts (sourced, not run): building, running a scenario as
# a real swarm checked against the reference, reading `coordinator metrics`, and
# checks that fail the script with a message.
#
# Set GROUNDING_SWARM_BIN_DIR to use already built binaries instead of building.

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
script="$(basename "$0")"
failures=0

build() {
  bin="${GROUNDING_SWARM_BIN_DIR:-}"
  if [ -z "$bin" ]; then
    # The whole workspace, as the tests build it: one set of features, so a
    # dependency is never compiled twice for two package sets.
    cargo build --release --quiet --workspace --manifest-path "$root/Cargo.toml"
    bin="${CARGO_TARGET_DIR:-$root/target}/release"
  fi
}

# parse_out DEFAULT "$@": sets $out from --out DIR (or DEFAULT); --help prints the
# script's header comment; anything else left is in $rest.
parse_out() {
  out="$1"
  shift
  rest=()
  while [ $# -gt 0 ]; do
    case "$1" in
      --out)
        [ $# -ge 2 ] || { echo "$script: --out needs a directory" >&2; exit 2; }
        out="$2"; shift 2 ;;
      -h|--help) sed -n '2,/^set -/p' "$0" | sed '$d' | sed 's/^# \{0,1\}//'; exit 0 ;;
      *) rest+=("$1"); shift ;;
    esac
  done
  mkdir -p "$out"
}

# parse_docs: sets $docs to 1 when $rest holds --docs (copy the figures the
# docs show into docs/figures/), 0 when not; anything else is exit 2.
parse_docs() {
  docs=0
  for a in "${rest[@]+"${rest[@]}"}"; do
    case "$a" in
      --docs) docs=1 ;;
      *) echo "$script: unknown argument: $a (see --help)" >&2; exit 2 ;;
    esac
  done
}

# swarm SCENARIO DIR: runs the scenario as real processes (coordinator, one agent
# per node, attacker processes) into DIR, the reference simulator into
# DIR.reference, checks they are bit-equal, and draws the run's figures.
swarm() {
  local scenario="$1" dir="$2"
  # The script owns its output folder: a run there from last time is replaced.
  "$bin/coordinator" run "$scenario" --out "$dir" --force | sed 's/^/  /'
  "$bin/coordinator" simulate "$scenario" --out "$dir.reference" --force >/dev/null
  if cmp -s "$dir/trajectories.csv" "$dir.reference/trajectories.csv"; then
    echo "  multi-process trajectories equal the in-process reference bit for bit"
  else
    fail "$dir: the swarm's trajectories differ from the reference simulator's"
  fi
  "$bin/coordinator" plot "$dir" >/dev/null
}

# metric DIR KEY: one value of `coordinator metrics DIR` (NA when absent or null).
metric() {
  "$bin/coordinator" metrics "$1" |
    awk -v k="$2" '$1 == k { v = $2 } END { print (v == "" || v == "-") ? "NA" : v }'
}

fail() {
  echo "$script: FAILED: $*" >&2
  failures=$((failures + 1))
}

# check "DESCRIPTION" AWK-EXPRESSION: the expression (numbers substituted in by the
# caller) must hold; a missing value (NA) fails it.
check() {
  local what="$1" expr="$2" missing='(^|[^A-Za-z_])NA($|[^A-Za-z_])'
  if [[ "$expr" =~ $missing ]]; then
    fail "$what (a value is missing: $expr)"
  elif awk "BEGIN { exit !($expr) }"; then
    echo "  ok: $what"
  else
    fail "$what ($expr)"
  fi
}

# finish: the exit status — non-zero when any check failed.
finish() {
  if [ "$failures" -gt 0 ]; then
    echo "$script: $failures check(s) failed: the run did not behave as the paper says" >&2
    exit 1
  fi
}
