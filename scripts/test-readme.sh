#!/usr/bin/env bash
# The README and every page under docs/ as a newcomer pastes them: every ```sh
# block of README.md after the first (whose two commands, the main job and the
# tests, CI runs itself), then every ```sh block of each page of docs/ (in the
# order of their names), in order, one shell per page, in the committed tree
# and nothing else. A command that fails fails the test, naming the page, the
# block and the command. Swarms run under a private shm base,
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

# One script per page of all its blocks, each announced, each command checked
# (README.md's first block skipped: CI runs its two commands itself).
pages=(README.md)
while IFS= read -r page; do pages+=("$page"); done < <(cd "$root" && git ls-files 'docs/*.md' | sort)
cd "$repo"
for page in "${pages[@]}"; do
  skip=0
  [ "$page" = README.md ] && skip=1
  awk -v page="$page" -v skip="$skip" '
    /^```sh/ { n++; if (n > skip) { inblock = 1; printf "block=%d; line=%d; echo \"== %s block %d (line %d) at ${SECONDS}s\"\n", n, NR, page, n, NR } ; next }
    /^```/ { inblock = 0; next }
    inblock { print }
  ' "$root/$page" > "$tmp/blocks.sh"
  if [ "$page" = README.md ] && [ ! -s "$tmp/blocks.sh" ]; then
    echo "test-readme: no shell block found in README.md" >&2
    exit 1
  fi
  [ -s "$tmp/blocks.sh" ] || continue
  status=0
  env -u CARGO_TARGET_DIR GROUNDING_SWARM_SHM="$tmp/shm" PAGE="$page" setsid bash -c '
    set -eE -o pipefail
    trap '\''echo "test-readme: $PAGE block $block (from line $line) failed: $BASH_COMMAND" >&2'\'' ERR
    source "$0"
  ' "$tmp/blocks.sh" &
  runner=$!
  wait "$runner" || status=$?
  runner=""
  if [ "$status" -ne 0 ]; then
    echo "test-readme: FAILED in $page (exit $status)" >&2
    exit 1
  fi
done
# Each user's swarms live in grounding-swarm-<uid> under the base.
left="$(ls -A "$tmp/shm" 2>/dev/null || true)"
if [ -n "$left" ]; then
  echo "test-readme: FAILED: swarms left behind: $left" >&2
  exit 1
fi
echo "test-readme: every block of README.md and docs/ ran as pasted (${SECONDS}s)"
