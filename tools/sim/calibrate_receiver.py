#!/usr/bin/python3
"""Fit the simulated receiver to the real u-blox M8T of UrbanNav TST (issue 19, item 3).

Runs `canyon sim --scene ... --gnss --receiver RX.yaml` and `canyon sim-vs-real` on the fit
segment (TOW 46701-46848) for each candidate receiver, and minimises

    objective = KS(C/N0, LOS) + KS(C/N0, NLOS_ANY)
              + |sim signals/epoch - real signals/epoch| / real signals/epoch
              + (1 - mean per-epoch Jaccard of the tracked sets)

(every term 0 for a perfect likeness, each on a 0..1 scale) by coordinate descent: each
parameter in turn is set to the best value of its grid with the others fixed, sweeps repeat
until one changes nothing (at most --max-sweeps). Start: the presets' ReceiverModel defaults.
The search is deterministic (fixed seed, fixed grids and order; ties keep the earlier value).

cn0_noise_db is not searched: it is white noise on each reported C/N0 (the tracking loops see
the noiseless value), so a large one widens the C/N0 distributions and buys a lower KS while
making the reported C/N0 jump from one second to the next far more than the real receiver's
(a free fit ends at the key's 5 dB limit with a median 1-s change of 5 dB against the real 1 dB).
It is set from the real file instead: the median |C/N0 change| between consecutive seconds of
a satellite on the fit segment is 0.6745 sqrt(2) sigma for Gaussian noise, rounded to 0.5 dB.

Then the fitted receiver and the default one are both scored on the score segment (TOW
47041-47185, never seen by the fit), and the fitted values are written as a receiver file
(config/receivers/m8t.yaml by default) that `canyon sim --receiver FILE` reads.

  tools/sim/calibrate_receiver.py --canyon build/bin/canyon --data ../shared/data \
      --work /tmp/calib --out config/receivers/m8t.yaml
"""

import argparse
import datetime
import gzip
import math
import os
import subprocess
import sys

KML = "hk_tst_whampoa_3d_building_kml/demo_HK_TST_fix.kml"
TST = "urbannav_hk_20190428_tst"
OBS = TST + "/COM3_190428_124409.obs.gz"
TRUTH = TST + "/groundTruth_TST.csv"
NAV = [TST + "/hksc1180.19n", TST + "/hksc1180.19b"]

# The presets' ReceiverModel defaults (tools/sim/scenario.h) of the searched keys.
DEFAULTS = {
    "cn0_zenith_dbhz": 48.0,
    "cn0_horizon_dbhz": 32.0,
    "tracking_threshold_dbhz": 22.0,
    "acquisition_threshold_dbhz": 27.0,
    "reflection_loss_db": 7.0,
    "cn0_noise_db": 1.0,
}


def frange(lo, hi, step):
    n = int(round((hi - lo) / step))
    return [round(lo + i * step, 6) for i in range(n + 1)]


# Search order and grids (inside read_receiver's allowed ranges).
GRIDS = [
    ("cn0_zenith_dbhz", frange(30.0, 50.0, 1.0)),
    ("cn0_horizon_dbhz", frange(10.0, 50.0, 1.0)),
    ("tracking_threshold_dbhz", frange(10.0, 24.0, 1.0)),
    ("acquisition_threshold_dbhz", frange(10.0, 30.0, 1.0)),
    ("reflection_loss_db", frange(1.0, 14.0, 1.0)),
]
KEYS = [k for k, _ in GRIDS] + ["cn0_noise_db"]


def valid(p):
    return (p["cn0_horizon_dbhz"] <= p["cn0_zenith_dbhz"]
            and p["tracking_threshold_dbhz"] <= p["acquisition_threshold_dbhz"])


def receiver_yaml(p, header=""):
    lines = [header] if header else []
    lines += ["%s: %g" % (k, p[k]) for k in KEYS]
    return "\n".join(lines) + "\n"


def parse_sim_vs_real(text):
    """The summary row and the per-class rows of `canyon sim-vs-real`'s Markdown tables."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in text.splitlines() if line.startswith("|") and "---" not in line]
    out = {"classes": {}}
    for r in rows:
        if r[0] == "epochs" or r[0] == "model class":
            continue
        if len(r) == 6:
            out["epochs"] = int(r[0])
            out["real_per_epoch"] = float(r[1])
            out["sim_per_epoch"] = float(r[2])
            out["jaccard_mean"] = float(r[4])
            out["jaccard_median"] = float(r[5])
        elif len(r) == 14:
            out["classes"][r[0]] = r
    return out


def ks(stats, cls):
    row = stats["classes"].get(cls)
    try:
        return float(row[7])
    except (TypeError, ValueError):
        return 1.0  # no simulated signal of the class: as unlike as it gets


def objective(stats):
    return (ks(stats, "LOS") + ks(stats, "NLOS_ANY") +
            abs(stats["sim_per_epoch"] - stats["real_per_epoch"]) / stats["real_per_epoch"] +
            (1.0 - stats["jaccard_mean"]))


class Runner:
    def __init__(self, args):
        self.a = args
        self.cache = {}
        self.runs = 0
        os.makedirs(args.work, exist_ok=True)

    def data(self, rel):
        return os.path.join(self.a.data, rel)

    def run(self, p, tow_range, tag, fresh=False):
        """sim-vs-real Markdown of receiver p on one TOW range (fresh: run again, so that
        sim_TAG/ holds this run's files)."""
        key = (tuple(p[k] for k in KEYS), tow_range)
        if key in self.cache and not fresh:
            return self.cache[key]
        rx = os.path.join(self.a.work, "rx_%s.yaml" % tag)
        out = os.path.join(self.a.work, "sim_%s" % tag)
        with open(rx, "w") as f:
            f.write(receiver_yaml(p))
        nav = []
        for n in NAV:
            nav += ["--nav", self.data(n)]
        sim = [self.a.canyon, "sim", "--scene", self.data(KML), "--trajectory", self.data(TRUTH),
               "--obs", self.data(OBS), "--tow-ranges", tow_range, "--gnss"] + nav + [
                   "--no-lidar", "--no-imu", "--receiver", rx, "--seed", str(self.a.seed),
                   "--out", out]
        subprocess.run(sim, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        svr = [self.a.canyon, "sim-vs-real", "--real", self.data(OBS), "--sim",
               os.path.join(out, "rover.obs"), "--truth", self.data(TRUTH), "--tow-ranges",
               tow_range] + nav
        text = subprocess.run(svr, check=True, capture_output=True, text=True).stdout
        self.runs += 1
        self.cache[key] = text
        return text

    def score(self, p, tow_range, tag="eval"):
        return objective(parse_sim_vs_real(self.run(p, tow_range, tag)))


def cn0_changes(path, tow_range):
    """|C/N0 change| (dB) between consecutive whole seconds of each G/C satellite's primary
    signal (S1C, S2I) in a RINEX 3 file, within tow_range (GPS seconds of week)."""
    lo, hi = (float(x) for x in tow_range.split("-"))
    col = {}
    last = {}
    out = []
    tow = None
    with (gzip.open(path, "rt") if path.endswith(".gz") else open(path)) as f:
        for line in f:
            if "END OF HEADER" in line:
                break
            if line[60:79] == "SYS / # / OBS TYPES" and line[0] in "GC":
                types = line[7:60].split()
                want = "S1C" if line[0] == "G" else "S2I"
                if want in types:
                    col[line[0]] = types.index(want)
        for line in f:
            if line.startswith(">"):
                y, mo, d, h, mi, sec = line[1:].split()[:6]
                day = datetime.date(int(y), int(mo), int(d))
                tow = ((day.isoweekday() % 7) * 86400 + int(h) * 3600 + int(mi) * 60 +
                       float(sec))
                continue
            sys_ = line[0]
            if sys_ not in col or tow is None or not lo - 0.5 <= tow <= hi + 0.5:
                continue
            i = col[sys_]
            field = line[3 + 16 * i:3 + 16 * i + 14].strip()
            if not field:
                continue
            sec_ = round(tow)
            prev = last.get(line[:3])
            if prev is not None and sec_ - prev[0] == 1:
                out.append(abs(float(field) - prev[1]))
            last[line[:3]] = (sec_, float(field))
    return sorted(out)


def median(v):
    return v[len(v) // 2] if v else float("nan")


def terms(text):
    s = parse_sim_vs_real(text)
    return ("objective %.3f = KS LOS %.3f + KS NLOS_ANY %.3f + |dn|/n %.3f + (1 - J) %.3f" %
            (objective(s), ks(s, "LOS"), ks(s, "NLOS_ANY"),
             abs(s["sim_per_epoch"] - s["real_per_epoch"]) / s["real_per_epoch"],
             1.0 - s["jaccard_mean"]))


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--canyon", default="build/bin/canyon")
    ap.add_argument("--data", default="../shared/data")
    ap.add_argument("--work", default="/tmp/canyon_calibrate_receiver")
    ap.add_argument("--out", default="config/receivers/m8t.yaml")
    ap.add_argument("--fit", default="46701-46848")
    ap.add_argument("--score", default="47041-47185")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--max-sweeps", type=int, default=3)
    a = ap.parse_args()
    r = Runner(a)

    p = dict(DEFAULTS)
    real_changes = cn0_changes(os.path.join(a.data, OBS), a.fit)
    sigma = median(real_changes) / (0.6745 * math.sqrt(2.0))
    p["cn0_noise_db"] = min(5.0, round(2.0 * sigma) / 2.0)
    print("real median 1-s |C/N0 change| %.2f dB (%d pairs): cn0_noise_db %g" %
          (median(real_changes), len(real_changes), p["cn0_noise_db"]), flush=True)
    best = r.score(p, a.fit)
    print("start (defaults): %.4f" % best, flush=True)
    for sweep in range(a.max_sweeps):
        changed = False
        for name, grid in GRIDS:
            for v in grid:
                q = dict(p)
                q[name] = v
                if not valid(q) or q == p:
                    continue
                f = r.score(q, a.fit)
                if f < best - 1e-9:
                    best, p, changed = f, q, True
            print("sweep %d %s = %g: %.4f" % (sweep + 1, name, p[name], best), flush=True)
        if not changed:
            break
    print("fit done after %d runs" % r.runs)

    report = []
    for label, tow in (("fit", a.fit), ("score", a.score)):
        for rx_name, rx in (("default", DEFAULTS), ("m8t", p)):
            text = r.run(rx, tow, "%s_%s" % (label, rx_name), fresh=True)
            sim_obs = os.path.join(a.work, "sim_%s_%s" % (label, rx_name), "rover.obs")
            change = ("median 1-s |C/N0 change| real %.2f dB, sim %.2f dB" %
                      (median(cn0_changes(os.path.join(a.data, OBS), tow)),
                       median(cn0_changes(sim_obs, tow))))
            report.append("## %s segment %s, %s receiver\n%s\n%s\n\n%s" %
                          (label, tow, rx_name, terms(text), change, text))
    with open(os.path.join(a.work, "report.md"), "w") as f:
        f.write("\n".join(report))
    print("\n".join(report))

    header = ("# u-blox M8T-class receiver fitted to UrbanNav TST (issue 19, item 3) by\n"
              "# tools/sim/calibrate_receiver.py on TOW %s (seed %d; score segment %s).\n"
              "# Objective: KS(C/N0 LOS) + KS(C/N0 NLOS) + |dn|/n + (1 - Jaccard):\n"
              "#   fit %.3f (defaults %.3f), score %.3f (defaults %.3f).\n"
              "# Keys of a scenario's receiver: section; absent keys keep the presets' defaults." %
              (a.fit, a.seed, a.score, best, r.score(DEFAULTS, a.fit), r.score(p, a.score),
               r.score(DEFAULTS, a.score)))
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(receiver_yaml(p, header))
    print("wrote %s" % a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
