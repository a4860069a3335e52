#!/usr/bin/env bash
# The test suite: installs what is missing, builds, checks formatting, runs every test with ctest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
bash scripts/build.sh
echo "== clang-format"
git ls-files -- '*.cpp' '*.hpp' | xargs clang-format --dry-run --Werror
echo "== ctest"
ctest --test-dir build --output-on-failure --timeout 600 -j "$(nproc)"
