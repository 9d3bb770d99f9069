#!/usr/bin/env bash
# Launch a swarm from the shell: the coordinator in join mode and one agent process
# per node, all in the background; wait for all of them; report how the run ended.
# The exit status is the coordinator's (0 done, 1 failed, 2 bad input, 130/143
# interrupted).
#
# Usage: scripts/swarm.sh SCENARIO.toml [coordinator run flags, e.g. --out DIR --rate 50]
# Set GROUNDING_SWARM_BIN_DIR to use already built binaries instead of building.
set -uo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  sed -n '2,9p' "$0"
  exit 2
fi
scenario="$1"
shift

bin_dir="${GROUNDING_SWARM_BIN_DIR:-}"
if [ -z "$bin_dir" ]; then
  cargo build --release --quiet --workspace --manifest-path "$root/Cargo.toml" || exit 2
  bin_dir="${CARGO_TARGET_DIR:-$root/target}/release"
fi

# Validate first: a bad scenario starts nothing.
info="$("$bin_dir/coordinator" check "$scenario")" || exit 2
read -r name n <<<"$info"

"$bin_dir/coordinator" run "$scenario" --join "$@" &
coordinator=$!
# Ctrl-C or a TERM to this script stops the coordinator, which stops the agents.
trap 'kill -TERM "$coordinator" 2>/dev/null' INT TERM

agents=()
for ((i = 0; i < n; i++)); do
  "$bin_dir/agent" --swarm "$name" --id "$i" &
  agents+=("$!")
done

wait "$coordinator"
status=$?
# Agents exit on the coordinator's STOP, or by themselves within seconds once its
# heartbeat stops; none outlives this script.
for pid in "${agents[@]}"; do
  wait "$pid" 2>/dev/null || true
done
case "$status" in
  0) echo "swarm.sh: swarm $name ($n agents) completed" >&2 ;;
  130 | 143) echo "swarm.sh: swarm $name interrupted (status $status)" >&2 ;;
  *) echo "swarm.sh: swarm $name failed (status $status)" >&2 ;;
esac
exit "$status"
