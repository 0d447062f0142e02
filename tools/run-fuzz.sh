#!/usr/bin/env bash
# Builds the libFuzzer configuration and runs every build-fuzz/bin/*_fuzz target in turn.
#
# usage: tools/run-fuzz.sh [seconds-per-target]     (default 20)
#   CANYON_FUZZ_RUNS=N     run N inputs per target instead of a time budget
#   CANYON_FUZZ_FILTER=re  only targets whose name matches the regex
#   CANYON_SHARED_DATA=dir recorded data for seeds (default ../shared/data)
#   CANYON_FUZZ_JOBS=N     build parallelism (default 2)
#   CANYON_FUZZ_BUILD_ONLY=1  build the targets and stop
# Seeds per target: tests/fuzz/corpus/<target>/ if present, plus the first 20 KB of every
# shared-data file matched by the globs in tests/fuzz/<target>.seeds. Exits non-zero when a
# target crashes, leaks, times out or fails to build; reproducers land in build-fuzz/artifacts/.
set -euo pipefail

seconds="${1:-20}"
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "run-fuzz.sh: seconds-per-target must be a positive integer, got '$seconds'" >&2
  exit 2
fi
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$root/build-fuzz"
shared="${CANYON_SHARED_DATA:-$root/../shared/data}"
jobs="${CANYON_FUZZ_JOBS:-2}"
seed_bytes=20480
max_len=65536

CC=clang-14 CXX=clang++-14 cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCANYON_BUILD_FUZZ=ON -DCANYON_BUILD_TESTS=ON -DCANYON_BUILD_BENCH=OFF \
  -DCANYON_SHARED_DATA="$shared" >/dev/null
ninja -C "$build" -j "$jobs" canyon_fuzz
[[ "${CANYON_FUZZ_BUILD_ONLY:-0}" == 1 ]] && exit 0

# Copies the first $seed_bytes bytes (inflated when gzip) of each file matched by the globs.
make_seeds() {
  local target="$1" dest="$2" list="$root/tests/fuzz/$target.seeds"
  [ -f "$list" ] && [ -d "$shared" ] || return 0
  local pattern file name
  while IFS= read -r pattern; do
    [[ -z "$pattern" || "$pattern" == \#* ]] && continue
    # shellcheck disable=SC2086  # the pattern is a glob on purpose
    for file in "$shared"/$pattern; do
      [ -f "$file" ] || continue
      name="$(basename "$(dirname "$file")")__$(basename "$file" .gz)"
      if [[ "$file" == *.gz ]]; then
        { gzip -dc "$file" || true; } | head -c "$seed_bytes" >"$dest/$name"
      else
        head -c "$seed_bytes" "$file" >"$dest/$name"
      fi
    done
  done <"$list"
}

status=0
shopt -s nullglob
targets=("$build"/bin/*_fuzz)
if [ ${#targets[@]} -eq 0 ]; then
  echo "run-fuzz.sh: no fuzz targets in $build/bin" >&2
  exit 1
fi
for bin in "${targets[@]}"; do
  target="$(basename "$bin")"
  if [ -n "${CANYON_FUZZ_FILTER:-}" ] && ! [[ "$target" =~ $CANYON_FUZZ_FILTER ]]; then continue; fi
  corpus="$build/corpus/$target"
  artifacts="$build/artifacts/$target"
  mkdir -p "$corpus" "$artifacts"
  make_seeds "$target" "$corpus"
  dirs=("$corpus")
  [ -d "$root/tests/fuzz/corpus/$target" ] && dirs+=("$root/tests/fuzz/corpus/$target")
  limit=(-max_total_time="$seconds")
  [ -n "${CANYON_FUZZ_RUNS:-}" ] && limit=(-runs="$CANYON_FUZZ_RUNS")
  echo "== $target: ${limit[*]}, corpus ${dirs[*]}"
  if "$bin" "${dirs[@]}" "${limit[@]}" -max_len="$max_len" -timeout=10 -rss_limit_mb=2048 \
    -print_final_stats=1 -artifact_prefix="$artifacts/" 2>"$build/$target.log"; then
    grep -E "^(Done|stat::number_of_executed_units|stat::peak_rss_mb)" "$build/$target.log" || true
  else
    status=1
    echo "!! $target failed; log $build/$target.log, reproducers in $artifacts/" >&2
    tail -n 40 "$build/$target.log" >&2
  fi
done
exit "$status"
