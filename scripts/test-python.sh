#!/usr/bin/env bash
# The Python package as a user gets it: one abi3 wheel built by maturin, installed
# into a fresh virtual environment per interpreter, then pytest over python/tests
# (the analysis against the topology command line, read_run on runs the test
# makes, bad input, the README's example). Builds the release binaries the tests
# compare against when they are missing. Everything it makes outside target/ is
# removed at the end.
#
# Usage: scripts/test-python.sh [--python INTERPRETER]... [-- pytest arguments]
#   (default: python3; CI adds python3.9, the oldest CPython the wheel claims)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
pythons=()
while [ $# -gt 0 ]; do
  case "$1" in
    --python) pythons+=("${2:?--python needs an interpreter}"); shift 2 ;;
    --) shift; break ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    *) echo "test-python.sh: unknown argument: $1 (see --help)" >&2; exit 2 ;;
  esac
done
[ ${#pythons[@]} -gt 0 ] || pythons=(python3)
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

echo "== wheel (maturin)"
python3 -m venv "$tmp/build"
"$tmp/build/bin/python" -m pip install --quiet "maturin>=1.9,<2"
# From python/, so that its .cargo/config.toml puts the build in target/python.
(cd "$root/python" && "$tmp/build/bin/maturin" build --release --locked --quiet -o "$tmp/dist")
wheel="$(ls "$tmp/dist"/*.whl)"
echo "built $(basename "$wheel"): $(du -k "$wheel" | cut -f1) KiB"
cargo build --release --quiet --workspace --manifest-path "$root/Cargo.toml"

for interpreter in "${pythons[@]}"; do
  echo "== pytest under $("$interpreter" --version)"
  venv="$tmp/venv-$(basename "$interpreter")"
  "$interpreter" -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --upgrade pip
  "$venv/bin/python" -m pip install --quiet "$wheel[test]"
  # From outside the source tree, so the installed wheel is what is tested.
  (cd "$tmp" && "$venv/bin/python" -m pytest -q -p no:cacheprovider "$root/python/tests" "$@")
done
