#!/usr/bin/env bash
# The main job: install dependencies, build canyon, canyon-listen and canyond, simulate urban canyon 1 (works from
# a fresh clone: the bundled MIT navigation file), replay it through canyond exactly as the
# vehicle runs it (sources -> queues -> fixed-latency estimator -> DDS on loopback) while
# `canyon listen` prints the first NavSolution samples, then the seed-style accuracy table:
# canyond's WLS rung, canyond's CR-WLS rung (LiDAR NLOS aiding), the same with seed A's LIO under
# it (estimator.lio: the LIO's position, fed back by the CR-WLS fixes), canyond's full ladder with the
# RTK-NE rung on top (the simulated base.obs) and RTKLIB rnx2rtkp -p 0, with
# the CDF plot. Then the bundled real drive (and UrbanNav-HK when ../shared/data is present).
#
#   CANYON_BUILD_DIR (build), CANYON_OUT_DIR (out), CANYON_SIM_DURATION (150 s of drive)
set -euo pipefail
cd "$(dirname "$0")/.."
./tools/install-deps.sh >/dev/null
build_dir=${CANYON_BUILD_DIR:-build}
cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
# Every program this script runs, built from a clean tree: `canyon listen` runs canyon-listen.
programs=(canyon canyon-listen canyond)
cmake --build "$build_dir" -j "$(nproc)" --target "${programs[@]}"
for p in "${programs[@]}"; do
  [[ -x "$build_dir/bin/$p" ]] || { echo "run-default: $build_dir/bin/$p was not built" >&2; exit 1; }
done
canyon="$build_dir/bin/canyon"
canyond="$build_dir/bin/canyond"
out=${CANYON_OUT_DIR:-out}
mkdir -p "$out"
duration=${CANYON_SIM_DURATION:-150}

# canyond's JSON lines (fixes of the GNSS epochs) as an RTKLIB .pos for `canyon eval`.
json_to_pos() {  # in.jsonl out.pos
  python3 - "$1" "$2" <<'PY'
import json, sys
rows = []
for line in open(sys.argv[1]):
    o = json.loads(line)
    if o.get("type") != "solution" or o.get("kind") != "fix":
        continue
    # RTKLIB's Q from canyond's quality: 1 fixed, 2 float, 4 DGNSS, 5 single.
    q = {"rtk_fixed": 1, "rtk_float": 2, "dgnss": 4}.get(o.get("quality"), 5)
    rows.append("%4d %10.3f %14.9f %14.9f %10.4f %3d %3d %8.4f %8.4f %8.4f %8.4f %8.4f %8.4f %6.2f %6.1f"
                % (o["week"], o["tow_s"], o["lat_deg"], o["lon_deg"], o["h_m"], q, o["n_used"],
                   o["sd_n_m"], o["sd_e_m"], o["sd_u_m"], 0, 0, 0, o.get("rtk_age_s", 0),
                   o.get("rtk_ratio", 0)))
with open(sys.argv[2], "w") as f:
    f.write("%  GPST          latitude(deg) longitude(deg)  height(m)   Q  ns   sdn(m)   sde(m)"
            "   sdu(m)  sdne(m)  sdeu(m)  sdun(m) age(s)  ratio\n")
    f.write("\n".join(rows) + "\n")
PY
}

echo "== canyon sim: urban canyon 1, ${duration} s =="
sim="$out/canyon1"
"$canyon" sim --preset canyon1 --nav tests/data/nagoya_static/base.nav \
  --start 2024-06-24T08:10:00 --duration "$duration" --out "$sim"

# DDS stays on the loopback interface (both ends read the same Cyclone configuration).
export CYCLONEDDS_URI="file://$PWD/config/cyclonedds-loopback.xml"

# The replay configurations write their JSON lines to out/: follow CANYON_OUT_DIR.
for c in canyond-replay canyond-replay-wls; do
  sed "s|path: out/|path: $out/|" "config/$c.yaml" >"$out/$c.yaml"
done
# The CR-WLS ladder alone (no RTK rung although the folder has base.obs).
sed -e "s|path: out/canyond-replay.jsonl|path: $out/canyond-replay-crwls.jsonl|" \
  -e "s|^  mode: auto|  mode: cr_wls|" config/canyond-replay.yaml >"$out/canyond-replay-crwls.yaml"

echo "== canyond --replay $sim --fast, WLS rung only =="
"$canyond" --config "$out/canyond-replay-wls.yaml" --replay "$sim" --fast 2>"$out/canyond-wls.log"
grep -E "ladder|epochs," "$out/canyond-wls.log" | sed 's/^[0-9-]*T[0-9:.]* //'
json_to_pos "$out/canyond-replay-wls.jsonl" "$out/canyon1.canyond-wls.pos"

echo "== canyond --replay $sim --fast, ladder CR-WLS -> WLS -> hold =="
"$canyond" --config "$out/canyond-replay-crwls.yaml" --replay "$sim" --fast 2>"$out/canyond-crwls.log"
grep -E "ladder|epochs,|LiDAR" "$out/canyond-crwls.log" | sed 's/^[0-9-]*T[0-9:.]* //'
json_to_pos "$out/canyond-replay-crwls.jsonl" "$out/canyon1.canyond-crwls.pos"

echo "== canyond --replay $sim --fast, ladder LIO (seed A's LiDAR-inertial odometry on CR-WLS) -> WLS -> hold =="
sed -e "s|path: $out/canyond-replay-crwls.jsonl|path: $out/canyond-replay-lio.jsonl|" \
  -e "s|^  mode: cr_wls|  mode: cr_wls\n  lio: true|" "$out/canyond-replay-crwls.yaml" >"$out/canyond-replay-lio.yaml"
"$canyond" --config "$out/canyond-replay-lio.yaml" --replay "$sim" --fast 2>"$out/canyond-lio.log"
grep -E "ladder|epochs,|LIO" "$out/canyond-lio.log" | sed 's/^[0-9-]*T[0-9:.]* //'
json_to_pos "$out/canyond-replay-lio.jsonl" "$out/canyon1.canyond-lio.pos"

echo "== canyond --replay $sim --fast, ladder RTK-NE -> CR-WLS -> WLS -> hold; canyon listen --count 5 =="
"$canyon" listen --count 5 --timeout 120 >"$out/listen.jsonl" &
listen_pid=$!
"$canyond" --config "$out/canyond-replay.yaml" --replay "$sim" --fast 2>"$out/canyond.log"
wait "$listen_pid"
grep -E "ladder|epochs,|LiDAR" "$out/canyond.log" | sed 's/^[0-9-]*T[0-9:.]* //'
echo "-- first NavSolution samples (canyon listen):"
cat "$out/listen.jsonl"
json_to_pos "$out/canyond-replay.jsonl" "$out/canyon1.canyond-auto.pos"

echo "== RTKLIB rnx2rtkp -p 0 on the same rover.obs =="
rnx2rtkp -p 0 -sys G,C -o "$out/canyon1.rtklib.pos" "$sim/rover.obs" "$sim/nav.rnx" 2>/dev/null
echo "== RTKLIB rnx2rtkp -p 2 (kinematic RTK) on the same rover.obs and base.obs =="
rnx2rtkp -p 2 -sys G,C -o "$out/canyon1.rtklib-rtk.pos" "$sim/rover.obs" "$sim/base.obs" \
  "$sim/nav.rnx" 2>/dev/null

echo "== accuracy against the simulator's truth =="
"$canyon" eval --truth "$sim/truth.csv" \
  --solution "$out/canyon1.canyond-wls.pos" --label canyond-wls \
  --solution "$out/canyon1.canyond-crwls.pos" --label canyond-cr-wls \
  --solution "$out/canyon1.canyond-lio.pos" --label canyond-lio \
  --solution "$out/canyon1.canyond-auto.pos" --label canyond-rtk-ne \
  --solution "$out/canyon1.rtklib.pos" --label rtklib-spp \
  --solution "$out/canyon1.rtklib-rtk.pos" --label rtklib-rtk \
  --plot "$out/canyon1.cdf.svg" --plot-title "canyon 1 (simulated): 2D error CDF"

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
  echo "(UrbanNav-HK data not found at $u: only the bundled drives were run)"
fi
echo "results, CDF plots (SVG), canyond logs and JSON lines in $out/"
