#!/usr/bin/env bash
# The README as a newcomer pastes it: every ```sh block after the first (whose
# two commands, the main job and the tests, CI runs itself), in order, in one
# shell, in the committed tree and nothing else. A command that fails fails the
# test, naming the block and the command. Swarms run under a private shm base,
# and everything the blocks make is removed at the end, pass or fail.
#
# Where the blocks run: this checkout itself when it holds the committed tree
# and nothing but build output (CI's fresh clone, whose release binaries are
# built by then), restored to that afterwards; otherwise a fresh clone of the
# committed tree, building into this checkout's target directory (its own
# crates are built again there).
#
# Usage: scripts/test-readme.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
target="${CARGO_TARGET_DIR:-$root/target}"
tmp="$(mktemp -d)"
runner=""
repo=""
in_place=0
cleanup() {
  # The blocks' processes, if a failure left any (they run in their own group).
  if [ -n "$runner" ]; then kill -- -"$runner" 2>/dev/null || true; fi
  if [ "$in_place" = 1 ]; then
    # Back to the committed tree: what the blocks changed (--docs redraws
    # figures) and every file they made, the build output kept.
    git -C "$root" checkout -q -- . || true
    git -C "$root" clean -ffdxq -e /target || true
  fi
  rm -rf "$tmp"
}
trap cleanup EXIT

# Anything but the committed tree, the build output and Python's byte code.
extra="$(git -C "$root" status --porcelain --ignored | grep -Ev '^!! (target/|(.*/)?__pycache__/)$' || true)"
if [ -z "$extra" ] && [ "$(cd "$target" 2>/dev/null && pwd -P)" = "$(cd "$root/target" 2>/dev/null && pwd -P)" ]; then
  in_place=1
  repo="$root"
  echo "test-readme: in this checkout (the committed tree, nothing else but build output)"
else
  git clone -q "$root" "$tmp/repo"
  # The clone builds into this checkout's target directory: the dependencies
  # are built already; only the clone's own crates are built again.
  ln -s "$target" "$tmp/repo/target"
  repo="$tmp/repo"
  echo "test-readme: in a fresh clone (this checkout holds more than the committed tree)"
fi
mkdir -p "$tmp/shm"

# One script of all the blocks, each announced, each command checked.
awk '
  /^```sh/ { n++; if (n > 1) { inblock = 1; printf "block=%d; line=%d; echo \"== README block %d (line %d) at ${SECONDS}s\"\n", n, NR, n, NR } ; next }
  /^```/ { inblock = 0; next }
  inblock { print }
' "$root/README.md" > "$tmp/blocks.sh"
[ -s "$tmp/blocks.sh" ] || { echo "test-readme: no shell block found" >&2; exit 1; }

cd "$repo"
status=0
env -u CARGO_TARGET_DIR GROUNDING_SWARM_SHM="$tmp/shm" setsid bash -c '
  set -eE -o pipefail
  trap '\''echo "test-readme: README block $block (from line $line) failed: $BASH_COMMAND" >&2'\'' ERR
  source "$0"
' "$tmp/blocks.sh" &
runner=$!
wait "$runner" || status=$?
runner=""
if [ "$status" -ne 0 ]; then
  echo "test-readme: FAILED (exit $status)" >&2
  exit 1
fi
# Each user's swarms live in grounding-swarm-<uid> under the base.
left="$(ls -A "$tmp/shm" 2>/dev/null || true)"
if [ -n "$left" ]; then
  echo "test-readme: FAILED: swarms left behind: $left" >&2
  exit 1
fi
echo "test-readme: every README block ran as pasted (${SECONDS}s)"
