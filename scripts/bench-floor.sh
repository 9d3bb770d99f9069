#!/usr/bin/env bash
# The floor under a paced swarm's CPU on this machine: bare processes that only
# wake up once per step, in the runtime's wake tree, at 50 Hz
# (runtime/examples/wake_floor.rs). A paced swarm with one process per agent
# cannot use less; compare with scripts/bench-idle.sh.
#
# Usage: scripts/bench-floor.sh [N ...]      (default: 20 100 200)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cargo build --release --quiet -p runtime --example wake_floor --manifest-path "$root/Cargo.toml"
floor="${CARGO_TARGET_DIR:-$root/target}/release/examples/wake_floor"
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(20 100 200)
# Placed as `coordinator run --rate 50` places a swarm of that size.
for n in "${sizes[@]}"; do "$floor" --n "$n" --rate 50; done
