#!/usr/bin/python3
"""Upper bound on the NLOS detection recall any HDL-32E sliding-window map can reach in a
simulated canyon (issue 4 analysis; numbers in the closing note).

A satellite is detected as NLOS when its ray meets map points before it leaves the map. The
ray enters the blocking building through a facade at height z; a level HDL-32E sees a facade
point at most tan(+10.67 deg) x range above the LiDAR, so with the sensor's 100 m range no map
holds facade points higher than z_lidar + 18.8 m, and a window reaching W m back along the drive
holds them up to z_lidar + tan(10.67 deg) * hypot(W, d) (d: horizontal distance to the entry).
Labelled NLOS whose entry point lies above that cannot be detected by any map from this sensor.

  /usr/bin/python3 tools/nlos_reach_bound.py config/scenarios/canyon1.yaml SIMDIR SATLOG.csv [W]

SIMDIR: `canyon sim` output (truth.csv, labels.csv); SATLOG: `canyon solve --sat-log` of a
seed-A mode (az/el per satellite and the class the pipeline gave); W: window length (80 m =
the default 40 keyframes x 2 m).
"""
import csv
import math
import sys

import numpy as np
import yaml

TOP_BEAM_DEG = 10.67
RANGE_M = 100.0
LIDAR_BELOW_ANTENNA_M = 0.28  # UrbanNav extrinsic body_T_LiDAR
WGS84_A = 6378137.0
WGS84_F = 1 / 298.257223563


def ecef(lat_rad, lon_rad, h_m):
    e2 = WGS84_F * (2 - WGS84_F)
    n = WGS84_A / math.sqrt(1 - e2 * math.sin(lat_rad) ** 2)
    return np.array([(n + h_m) * math.cos(lat_rad) * math.cos(lon_rad),
                     (n + h_m) * math.cos(lat_rad) * math.sin(lon_rad),
                     (n * (1 - e2) + h_m) * math.sin(lat_rad)])


def main():
    scenario, sim_dir, sat_log = sys.argv[1:4]
    window_m = float(sys.argv[4]) if len(sys.argv) > 4 else 80.0
    sc = yaml.safe_load(open(scenario))
    o = sc["origin"]
    lat0, lon0 = math.radians(o["lat_deg"]), math.radians(o["lon_deg"])
    origin = ecef(lat0, lon0, o["h_m"])
    enu = np.array([
        [-math.sin(lon0), math.cos(lon0), 0],
        [-math.sin(lat0) * math.cos(lon0), -math.sin(lat0) * math.sin(lon0), math.cos(lat0)],
        [math.cos(lat0) * math.cos(lon0), math.cos(lat0) * math.sin(lon0), math.sin(lat0)]])
    truth = {}
    for r in csv.reader(open(f"{sim_dir}/truth.csv")):
        if r[0] == "week":
            continue
        p = ecef(math.radians(float(r[2])), math.radians(float(r[3])), float(r[4]))
        truth[round(float(r[1]))] = enu @ (p - origin)
    walls = []
    for b in sc["buildings"]:
        fp = [np.array(v, float) for v in b["footprint_m"]]
        walls += [(fp[i], fp[(i + 1) % len(fp)], b["height_m"]) for i in range(len(fp))]

    def entry(p, u):  # first facade the ray p + s u enters: (horizontal distance, height)
        best = None
        for a, b, height in walls:
            d = b - a
            m = np.array([[u[0], -d[0]], [u[1], -d[1]]])
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            s, t = np.linalg.solve(m, a - p[:2])
            z = p[2] + s * u[2]
            if s <= 0 or not 0 <= t <= 1 or not 0 <= z <= height:
                continue
            if best is None or s < best[0]:
                best = (s, s * math.hypot(u[0], u[1]), z)
        return best

    labels = {(round(float(r["tow"])), r["sat"]): r["class"]
              for r in csv.DictReader(open(f"{sim_dir}/labels.csv"))}
    tan_top = math.tan(math.radians(TOP_BEAM_DEG))
    n = detected = reach_any = reach_window = no_direction = 0
    for r in csv.DictReader(open(sat_log)):
        key = (round(float(r["tow"])), r["sat"])
        if labels.get(key) != "NLOS" or key[0] not in truth:
            continue
        if not r["az_deg"] or not r["el_deg"]:
            no_direction += 1  # epoch without a position: the pipeline could not classify
            continue
        az, el = math.radians(float(r["az_deg"])), math.radians(float(r["el_deg"]))
        u = np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])
        p = truth[key[0]]
        n += 1
        detected += r["class"] in ("NLOS", "CNLOS", "FNLOS")
        e = entry(p, u)
        z_lidar = p[2] - LIDAR_BELOW_ANTENNA_M
        # No facade entry: a bus or a tree blocks it, low enough for any scan.
        if e is None or e[2] <= z_lidar + RANGE_M * tan_top:
            reach_any += 1
        if e is None or e[2] <= z_lidar + math.hypot(window_m, e[1]) * tan_top:
            reach_window += 1
    print(f"labelled NLOS {n}: detected {detected} (recall {detected / n:.3f}); "
          f"ceiling with a {window_m:.0f} m window {reach_window / n:.3f}; "
          f"ceiling with any window (100 m range) {reach_any / n:.3f}; "
          f"{no_direction} more without azimuth/elevation (no fix) left out")


if __name__ == "__main__":
    main()
