#!/usr/bin/env bash
# The floor under the runtime's speed on this machine: bare processes that only
# wake up, in the runtime's wake tree (coordinator/examples/wake_floor.rs), paced at
# 50 Hz and free-running. A swarm with one process per agent cannot do better;
# compare with scripts/bench-idle.sh and `coordinator bench`.
#
# Usage: scripts/bench-floor.sh [N ...]      (default: 20 100 200)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cargo build --release --quiet -p coordinator --example wake_floor --manifest-path "$root/Cargo.toml"
floor="${CARGO_TARGET_DIR:-$root/target}/release/examples/wake_floor"
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(20 100 200)
# Placed as `coordinator run` places a swarm of that size at that rate.
for n in "${sizes[@]}"; do "$floor" --n "$n" --rate 50; done
for n in "${sizes[@]}"; do "$floor" --n "$n" --rate 0; done
