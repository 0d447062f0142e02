#!/usr/bin/env bash
# The main job: install dependencies, build, and solve the bundled default drive(s), printing the
# accuracy table of canyon next to RTKLIB's rnx2rtkp on the same files.
#
# Bundled (always): tests/data/nagoya_static (MIT, Septentrio static, known position).
# When ../shared/data is present: also UrbanNav-HK 2019 TST (the urban canyon drive).
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh >/dev/null
build_dir=${CANYON_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build_dir" -j "$(nproc)" --target canyon
canyon="$build_dir/bin/canyon"
out=${CANYON_OUT_DIR:-out}
mkdir -p "$out"

run_set() {  # name obs truth systems_canyon systems_rtklib nav...
  local name=$1 obs=$2 truth=$3 sys_c=$4 sys_r=$5
  shift 5
  local nav_args=()
  for n in "$@"; do nav_args+=(--nav "$n"); done
  echo "== $name =="
  "$canyon" solve --obs "$obs" "${nav_args[@]}" --systems "$sys_c" \
    --out "$out/$name.canyon.pos" --sat-log "$out/$name.sats.csv" --nmea "$out/$name.nmea"
  local plain="$out/$name.obs"
  case "$obs" in *.gz) gzip -dc "$obs" >"$plain" ;; *) cp "$obs" "$plain" ;; esac
  rnx2rtkp -p 0 -sys "$sys_r" -o "$out/$name.rtklib.pos" "$plain" "$@" 2>/dev/null
  "$canyon" eval --truth "$truth" \
    --solution "$out/$name.canyon.pos" --label canyon-wls \
    --solution "$out/$name.rtklib.pos" --label rtklib-spp \
    --plot "$out/$name.cdf.svg"
  echo "-- on the epochs where RTKLIB has a solution:"
  "$canyon" eval --truth "$truth" --common-with "$out/$name.rtklib.pos" \
    --solution "$out/$name.canyon.pos" --label canyon-wls \
    --solution "$out/$name.rtklib.pos" --label rtklib-spp
  rm -f "$plain"
}

d=tests/data/nagoya_static
run_set nagoya_static "$d/rover.obs.gz" "$d/rover_position.txt" GREC G,R,E,C "$d/base.nav"

shared=${CANYON_SHARED_DATA:-../shared/data}
u="$shared/urbannav_hk_20190428_tst"
if [[ -d "$u" ]]; then
  run_set urbannav_tst_2019 "$u/COM3_190428_124409.obs.gz" "$u/groundTruth_TST.csv" GC G,C \
    "$u/hksc1180.19n" "$u/hksc1180.19b"
else
  echo "(UrbanNav-HK data not found at $u: only the bundled drive was run)"
fi
echo "results, CDF plots (SVG), NMEA and per-satellite logs in $out/"
