#!/usr/bin/env bash
# The test command: install dependencies, build from scratch (Release + assertions), run ctest,
# then a short fuzz pass over every parser.
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh
build_dir=${CANYON_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCANYON_ASSERTIONS=ON
cmake --build "$build_dir" -j "$(nproc)"
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)"
if [[ "${CANYON_SKIP_FUZZ:-0}" != 1 && -x tools/run-fuzz.sh ]]; then
  ./tools/run-fuzz.sh "${CANYON_FUZZ_SECONDS:-10}"
fi
