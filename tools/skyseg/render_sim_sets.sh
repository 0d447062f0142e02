#!/bin/sh
# Renders the canyon-sim fisheye sets train_skyseg.py reads (--sim-dir / --sim-eval-dir).
#   tools/skyseg/render_sim_sets.sh BUILD/bin/canyon OUT [SHARED_DATA]
# Training: preset canyon1 at seeds 2-5 (seed 1 is the NLOS test drive) and the sensor-only TST scene (PolyU building model
# along the real UrbanNav drive, seeds 1-2). Held out (never trained on): preset canyon2 (another
# street: 12.1 m wide, 65 m buildings) at seed 7. 256x256 equidistant 185 deg (the defaults),
# one frame every 2 s; each frame draws its own sky, sun, facades and exposure.
set -eu
bin=$1
out=$2
shared=${3:-$(dirname "$0")/../../../shared/data}
mkdir -p "$out"
printf 'rate_hz: 0.5\n' > "$out/cam.yaml"
preset() {  # NAME SEED
  rm -rf "$out/$1_s$2"
  "$bin" sim --preset "$1" --seed "$2" --nav "$(dirname "$0")/../../tests/data/nagoya_static/base.nav" \
    --start 2024-06-24T08:10:00 --duration 330 --no-lidar --no-imu \
    --fisheye "$out/cam.yaml" --out "$out/$1_s$2" > "$out/$1_s$2.log" 2>&1
}
for s in 2 3 4 5; do preset canyon1 "$s"; done
preset canyon2 7
u=$shared/urbannav_hk_20190428_tst
for s in 1 2; do
  rm -rf "$out/tst_s$s"
  "$bin" sim --scene "$shared/hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml" \
    --trajectory "$u/groundTruth_TST.csv" --obs "$u/COM3_190428_124409.obs.gz" \
    --tow-ranges 46701-46848,47041-47185 --seed "$s" --no-lidar --no-imu \
    --fisheye "$out/cam.yaml" --out "$out/tst_s$s" > "$out/tst_s$s.log" 2>&1
done
