#!/usr/bin/env bash
# The test command: install dependencies, the README's main job on a short drive (it must print
# the accuracy table), build from scratch (Release + assertions), run ctest (readme_commands:
# every program the README shows answers --help), then a short fuzz pass over every parser (its
# clang build in the background meanwhile).
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh
build_dir=${CANYON_BUILD_DIR:-build}
mkdir -p "$build_dir"

# The fuzz build (clang, its own folder build-fuzz) runs in the background at the lowest priority
# from here until ctest ends: it takes the CPU the main job and the tests leave idle (the live
# tests wait on the wall clock), so only the fuzzing itself comes after ctest.
fuzz=0
[[ "${CANYON_SKIP_FUZZ:-0}" != 1 && -x tools/run-fuzz.sh ]] && fuzz=1
fuzz_build_pid=
if [[ $fuzz == 1 ]]; then
  CANYON_FUZZ_BUILD_ONLY=1 nice -n 19 ./tools/run-fuzz.sh >"$build_dir/fuzz-build.log" 2>&1 &
  fuzz_build_pid=$!
  # (Same session on purpose: with the scheduler's autogroups a new session would get half the
  # CPU whatever its nice level.) On an early exit the build and its ninja stop too.
  trap 'pkill -P "$fuzz_build_pid" 2>/dev/null; kill "$fuzz_build_pid" 2>/dev/null; pkill -f "ninja -C $PWD/build-fuzz" 2>/dev/null || true' EXIT
fi

# The README's main job on a short drive, first, in the same build folder: it builds only what it
# runs, so a program it runs but does not build fails here as it would for a user on a fresh
# clone. It must exit 0 and print the accuracy table with canyond's rows.
if [[ "${CANYON_SKIP_MAIN_JOB:-0}" != 1 ]]; then
  main_log="$build_dir/main-job.log"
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
if [[ $fuzz == 1 ]]; then
  if ! wait "$fuzz_build_pid"; then
    echo "ci-test: the fuzz build failed:" >&2
    tail -n 60 "$build_dir/fuzz-build.log" >&2
    exit 1
  fi
  trap - EXIT
  ./tools/run-fuzz.sh "${CANYON_FUZZ_SECONDS:-5}"
fi
