#!/usr/bin/env bash
# The test command: install dependencies, the README's main job on a short drive (it must print
# the accuracy table), build from scratch (Release + assertions), run ctest (readme_commands:
# every program the README shows answers --help), then a short fuzz pass over every parser.
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh
build_dir=${CANYON_BUILD_DIR:-build}

# The README's main job on a short drive, first, in the same build folder: it builds only what it
# runs, so a program it runs but does not build fails here as it would for a user on a fresh
# clone. It must exit 0 and print the accuracy table with canyond's rows.
if [[ "${CANYON_SKIP_MAIN_JOB:-0}" != 1 ]]; then
  main_log="$build_dir/main-job.log"
  mkdir -p "$build_dir"
  CANYON_SIM_DURATION=${CANYON_MAIN_JOB_DURATION:-30} CANYON_BUILD_DIR="$build_dir" \
    CANYON_OUT_DIR="$build_dir/main-job" ./tools/run-default.sh 2>&1 | tee "$main_log"
  for row in '^solution +n_truth +n_eval' '^canyond-wls +[0-9]+ +[0-9]+' '^canyond-cr-wls +[0-9]+ +[0-9]+' '^canyond-lio +[0-9]+ +[0-9]+' \
             '^canyond-rtk-ne +[0-9]+ +[0-9]+'; do
    if ! grep -qE "$row" "$main_log"; then
      echo "ci-test: the main job printed no accuracy table (no line matching '$row')" >&2
      exit 1
    fi
  done
fi

cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCANYON_ASSERTIONS=ON
cmake --build "$build_dir" -j "$(nproc)"
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)"
if [[ "${CANYON_SKIP_FUZZ:-0}" != 1 && -x tools/run-fuzz.sh ]]; then
  ./tools/run-fuzz.sh "${CANYON_FUZZ_SECONDS:-5}"
fi
