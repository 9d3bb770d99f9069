#!/usr/bin/env bash
# CPU of a whole swarm (coordinator + agents) while it waits and while it runs
# paced: prints the share of one core, sampled from /proc/<pid>/schedstat over a
# window that starts after every agent has joined.
#
# Usage: scripts/bench-idle.sh [N ...]      (default: 20 200)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cargo build --release --quiet --workspace --manifest-path "$root/Cargo.toml"
bin="${CARGO_TARGET_DIR:-$root/target}/release"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(20 200)

cpu_sample() { # "pid ns" for every process whose command line names the swarm
  local p
  for p in $(pgrep -f -- "$1" || true); do
    echo "$p $(cut -d' ' -f1 "/proc/$p/schedstat" 2>/dev/null || echo 0)"
  done | sort
}

measure() { # name, window seconds, coordinator flags...
  local name="$1" window="$2"
  shift 2
  "$bin/coordinator" run "$tmp/$name.toml" --out "$tmp/$name" "$@" >/dev/null 2>&1 &
  local pid=$!
  until grep -q "all agents joined" "$tmp/$name/run.log" 2>/dev/null; do sleep 0.1; done
  sleep 0.5
  local a b
  a=$(cpu_sample "$name")
  sleep "$window"
  b=$(cpu_sample "$name")
  wait "$pid" || true
  # Only processes present in both samples: the swarm's members.
  join <(echo "$a") <(echo "$b") |
    awk -v w="$window" '{ d += $3 - $2 } END { printf "%.2f", 100 * d / (w * 1e9) }'
}

printf '%6s %22s %22s\n' N "waiting (% of a core)" "--rate 50 (% of a core)"
for n in "${sizes[@]}"; do
  for mode in hold rate; do
    name="idle$n$mode$$"
    steps=1
    [ "$mode" = rate ] && steps=400
    "$bin/coordinator" check >/dev/null
    sed -e "s/^name = .*/name = \"$name\"/" -e "s/^steps = .*/steps = $steps/" \
      -e "s/^n = .*/n = $n/" "$root/scenarios/network.toml" >"$tmp/$name.toml"
  done
  h=$(measure "idle${n}hold$$" 3 --hold 5)
  r=$(measure "idle${n}rate$$" 3 --rate 50)
  printf '%6s %22s %22s\n' "$n" "$h" "$r"
done
