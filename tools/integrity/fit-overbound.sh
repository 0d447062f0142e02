#!/usr/bin/env bash
# Refits the shipped overbound tables (config/integrity/overbound_*.csv) from the recorded data:
# the pseudorange errors of every signal at the ground truth (`canyon pr-errors`), overbounded by a
# zero-mean Gaussian per elevation bin (core/integrity/overbound.h); the simulated canyon 1 by its
# labelled classes (SIMDIR = `canyon sim --preset canyon1 --no-lidar --no-imu --no-fisheye`) and by
# the classes CR-WLS's LiDAR gave (SIMDIR = `canyon sim --preset canyon1`, SATLOG its sat log). Usage:
#   tools/integrity/fit-overbound.sh [BUILD_DIR]      (CANYON_SHARED_DATA: ../shared/data)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="${1:-$root/build}/bin/canyon"
shared="${CANYON_SHARED_DATA:-$root/../shared/data}"
out="$root/config/integrity"
bins=15,30,45,60,90
sim=""  # the simulated run's folder, once made

fit() {  # name, then pr-errors arguments
  local name="$1"
  shift
  local tmp args="${*//$shared/\$CANYON_SHARED_DATA}"
  args="${args//$root\//}"
  [[ -n "$sim" ]] && args="${args//$sim\//SIMDIR/}"
  tmp="$(mktemp)"
  "$bin" pr-errors "$@" --el-bins "$bins" --overbound-out "$tmp" >/dev/null
  {
    echo "# Two-sided Gaussian overbounds of pseudorange errors at the ground truth ($name)."
    echo "# Refit: tools/integrity/fit-overbound.sh  (canyon pr-errors $args)"
    cat "$tmp"
  } >"$out/overbound_$name.csv"
  rm -f "$tmp"
  echo "wrote $out/overbound_$name.csv"
}

d="$root/tests/data/nagoya_static"
fit nagoya_static_open_sky --obs "$d/rover.obs.gz" --nav "$d/base.nav" \
  --truth "$d/rover_position.txt"
# The simulator's canyon 1 (whole drive, GNSS only) with its labels: tables by true class.
sim="$(mktemp -d)"  # (set before fit reads it)
trap 'rm -rf "$sim"' EXIT
"$bin" sim --preset canyon1 --no-lidar --no-imu --no-fisheye --out "$sim" >/dev/null 2>&1
fit sim_canyon1 --obs "$sim/rover.obs" --nav "$sim/nav.rnx" --truth "$sim/truth.csv" \
  --classes "$sim/labels.csv" --clock "$sim/rover_clock.csv"
# The same street by the classes CR-WLS's LiDAR gave (its sat log): the table for a monitor that
# only knows those classes (its LOS include the NLOS the LiDAR cannot see).
"$bin" sim --preset canyon1 --out "$sim" >/dev/null 2>&1
"$bin" solve --mode cr-wls --obs "$sim/rover.obs" --nav "$sim/nav.rnx" --lidar "$sim/lidar.pcap" \
  --imu "$sim/imu.xbus" --quiet --out "$sim/cr-wls.pos" --sat-log "$sim/cr-wls-sats.csv"
fit sim_canyon1_lidar_classes --obs "$sim/rover.obs" --nav "$sim/nav.rnx" --truth "$sim/truth.csv" \
  --classes "$sim/cr-wls-sats.csv" --clock "$sim/rover_clock.csv"
u="$shared/urbannav_hk_20190428_tst"
if [[ -d "$u" ]]; then
  fit urbannav_tst_2019 --obs "$u/COM3_190428_124409.obs.gz" --nav "$u/hksc1180.19n" \
    --nav "$u/hksc1180.19b" --truth "$u/groundTruth_TST.csv"
else
  echo "fit-overbound: $u not found: only the bundled Nagoya table was refit" >&2
fi
