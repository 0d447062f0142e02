#!/usr/bin/python3
"""Fit the simulated receiver to the real u-blox M8T of UrbanNav TST (issue 19, item 3).

Runs `canyon sim --scene ... --gnss --receiver RX.yaml` and `canyon sim-vs-real` on the fit
segment (TOW 46701-46848) for each candidate receiver, and minimises

    objective = KS(C/N0, LOS) + KS(C/N0, NLOS_ANY)
              + |sim signals/epoch - real signals/epoch| / real signals/epoch
              + (1 - mean per-epoch Jaccard of the tracked sets)
              + KS(pseudorange error, NLOS_ANY)
              + min(1, |median NLOS_ANY error sim - real| / |real|)
              + min(1, |WLS 2-D mean sim - real| / real)
              + min(1, |median 1-s |C/N0 change| sim - real| / real)

(every term 0 for a perfect likeness, each on a 0..1 scale; one per acceptance statistic of
issue 19) by coordinate descent: each parameter in turn is set to the best value of its grid
with the others fixed, sweeps repeat until one changes nothing (at most --max-sweeps). Start:
the presets' ReceiverModel defaults, or --start RX.yaml's keys on them. The search is
deterministic (fixed seed, fixed grids and order; ties keep the earlier value). The WLS is
`canyon solve --mode wls --systems GC` on each file, `canyon eval` against the truth on the
range. --objective cn0 keeps the first slice's four terms only.

The propagation keys the building model lacks (ReceiverModel: the per-satellite Gauss-Markov
C/N0 fade, diffuse scattering, the LOS blocker, the extra diffraction loss) are searched too;
diffuse_scattering is on in every candidate (scatter_loss_db at its 40 dB top is as good as off).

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
    "diffraction_loss_db": 0.0,
    "cn0_fade_sigma_db": 0.0,
    "cn0_fade_tau_s": 30.0,
    "diffuse_scattering": "false",
    "scatter_loss_db": 20.0,
    "scatter_excess_min_m": 0.0,
    "scatter_excess_mean_m": 20.0,
    "blocker_rate_hz": 0.0,
    "blocker_max_elevation_deg": 60.0,
    "blocker_duration_s": 10.0,
    "blocker_loss_db": 25.0,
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
    ("diffraction_loss_db", frange(0.0, 20.0, 2.0)),
    ("cn0_fade_sigma_db", frange(0.0, 8.0, 0.5)),
    ("cn0_fade_tau_s", [2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0]),
    ("scatter_loss_db", frange(6.0, 30.0, 1.0) + [40.0]),
    ("scatter_excess_mean_m", [2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0, 80.0, 120.0, 160.0]),
    ("scatter_excess_min_m", [0.0, 2.0, 5.0, 10.0, 15.0, 20.0]),
    ("blocker_rate_hz", [0.0, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2]),
    ("blocker_max_elevation_deg", [20.0, 30.0, 45.0, 60.0, 75.0, 90.0]),
    ("blocker_duration_s", [2.0, 5.0, 10.0, 20.0, 40.0, 80.0]),
    ("blocker_loss_db", [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0]),
]
KEYS = [k for k, _ in GRIDS] + ["cn0_noise_db", "diffuse_scattering"]


def valid(p):
    return (p["cn0_horizon_dbhz"] <= p["cn0_zenith_dbhz"]
            and p["tracking_threshold_dbhz"] <= p["acquisition_threshold_dbhz"])


def receiver_yaml(p, header=""):
    lines = [header] if header else []
    lines += ["%s: %s" % (k, p[k] if isinstance(p[k], str) else "%g" % p[k]) for k in KEYS]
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
    for line in text.splitlines():
        if line.startswith("WLS 2-D mean real"):
            f = line.split()
            out["wls_real"], out["wls_sim"] = float(f[4]), float(f[7])
        if line.startswith("C/N0 1-s change median real"):
            f = line.split()
            out["change_real"], out["change_sim"] = float(f[5]), float(f[8])
    return out


def ks(stats, cls):
    row = stats["classes"].get(cls)
    try:
        return float(row[7])
    except (TypeError, ValueError):
        return 1.0  # no simulated signal of the class: as unlike as it gets


def cell(stats, cls, col):
    row = stats["classes"].get(cls)
    try:
        return float(row[col])
    except (TypeError, ValueError):
        return float("nan")


def ks_err(stats, cls):
    v = cell(stats, cls, 13)
    return 1.0 if math.isnan(v) else v


def median_term(stats):
    real, sim = cell(stats, "NLOS_ANY", 9), cell(stats, "NLOS_ANY", 10)
    if math.isnan(real) or math.isnan(sim) or real == 0.0:
        return 1.0
    return min(1.0, abs(sim - real) / abs(real))


def wls_term(stats):
    real, sim = stats.get("wls_real", float("nan")), stats.get("wls_sim", float("nan"))
    if math.isnan(real) or math.isnan(sim) or real == 0.0:
        return 1.0
    return min(1.0, abs(sim - real) / real)


FULL = True  # --objective full (the default) or cn0


def objective(stats):
    base = (ks(stats, "LOS") + ks(stats, "NLOS_ANY") +
            abs(stats["sim_per_epoch"] - stats["real_per_epoch"]) / stats["real_per_epoch"] +
            (1.0 - stats["jaccard_mean"]))
    if not FULL:
        return base
    return (base + ks_err(stats, "NLOS_ANY") + median_term(stats) + wls_term(stats) +
            change_term(stats))


def change_term(stats):
    real, sim = stats.get("change_real", float("nan")), stats.get("change_sim", float("nan"))
    if math.isnan(real) or math.isnan(sim) or real == 0.0:
        return 1.0
    return min(1.0, abs(sim - real) / real)


def eval_2d_means(text):
    """label -> 2D_mean of `canyon eval`'s table."""
    lines = [l.split() for l in text.splitlines() if l.strip()]
    head = lines[0]
    col = head.index("2D_mean")
    return {l[0]: float(l[col]) for l in lines[1:] if len(l) == len(head)}


class Runner:
    def __init__(self, args):
        self.a = args
        self.cache = {}
        self.runs = 0
        os.makedirs(args.work, exist_ok=True)

    def data(self, rel):
        return os.path.join(self.a.data, rel)

    def run(self, p, tow_range, tag, fresh=False, seed=None):
        """sim-vs-real Markdown of receiver p on one TOW range (fresh: run again, so that
        sim_TAG/ holds this run's files); seed: --seed's by default."""
        seed = self.a.seed if seed is None else seed
        key = (tuple(p[k] for k in KEYS), tow_range, seed)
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
                   "--no-lidar", "--no-imu", "--receiver", rx, "--seed", str(seed),
                   "--out", out]
        subprocess.run(sim, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        svr = [self.a.canyon, "sim-vs-real", "--real", self.data(OBS), "--sim",
               os.path.join(out, "rover.obs"), "--truth", self.data(TRUTH), "--tow-ranges",
               tow_range] + nav
        text = subprocess.run(svr, check=True, capture_output=True, text=True).stdout
        if FULL:
            sim_obs = os.path.join(out, "rover.obs")
            text += "\n" + self.wls(sim_obs, tow_range, tag)
            # The C/N0's second-to-second change: white noise and the fade's fast part together
            # must not jump more than the real receiver's (a fast, deep fade buys KS that way).
            key_real = ("change", tow_range)
            if key_real not in self.cache:
                self.cache[key_real] = median(cn0_changes(self.data(OBS), tow_range))
            text += "C/N0 1-s change median real %.4f dB sim %.4f dB\n" % (
                self.cache[key_real], median(cn0_changes(sim_obs, tow_range)))
        self.runs += 1
        self.cache[key] = text
        return text

    def wls(self, sim_obs, tow_range, tag):
        """`canyon eval` of WLS on the real and the simulated file (the real one solved once)."""
        nav = []
        for n in NAV:
            nav += ["--nav", self.data(n)]
        real_pos = os.path.join(self.a.work, "real_wls.pos")
        if not os.path.exists(real_pos):
            subprocess.run([self.a.canyon, "solve", "--obs", self.data(OBS), "--systems", "GC",
                            "--mode", "wls", "--out", real_pos] + nav, check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        sim_pos = os.path.join(self.a.work, "sim_wls_%s.pos" % tag)
        subprocess.run([self.a.canyon, "solve", "--obs", sim_obs, "--systems", "GC", "--mode",
                        "wls", "--out", sim_pos] + nav, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        ev = subprocess.run([self.a.canyon, "eval", "--solution", real_pos, "--label", "real",
                             "--solution", sim_pos, "--label", "sim", "--truth",
                             self.data(TRUTH), "--tow-ranges", tow_range], check=True,
                            capture_output=True, text=True).stdout
        m = eval_2d_means(ev)
        return "WLS 2-D mean real %.3f m sim %.3f m\n" % (m["real"], m["sim"])

    def score(self, p, tow_range, tag="eval"):
        """The objective's mean over --seeds seeds from --seed (the fade, blocker and scatter
        draws make one seed's statistics a noisy estimate of the receiver's)."""
        seeds = range(self.a.seed, self.a.seed + self.a.seeds)
        return sum(objective(parse_sim_vs_real(self.run(p, tow_range, tag, seed=s)))
                   for s in seeds) / len(seeds)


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
    out = ("objective %.3f = KS LOS %.3f + KS NLOS_ANY %.3f + |dn|/n %.3f + (1 - J) %.3f" %
           (objective(s), ks(s, "LOS"), ks(s, "NLOS_ANY"),
            abs(s["sim_per_epoch"] - s["real_per_epoch"]) / s["real_per_epoch"],
            1.0 - s["jaccard_mean"]))
    if FULL:
        out += (" + err KS NLOS_ANY %.3f + median term %.3f + WLS term %.3f + C/N0 change term "
                "%.3f" % (ks_err(s, "NLOS_ANY"), median_term(s), wls_term(s), change_term(s)))
    return out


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
    ap.add_argument("--seeds", type=int, default=1,
                    help="seeds averaged in each objective (--seed, --seed + 1, ...)")
    ap.add_argument("--start", default="",
                    help="receiver YAML whose keys start the search (on the defaults)")
    ap.add_argument("--objective", choices=["full", "cn0"], default="full")
    a = ap.parse_args()
    global FULL
    FULL = a.objective == "full"
    r = Runner(a)

    p = dict(DEFAULTS)
    if a.start:
        with open(a.start) as f:
            for line in f:
                line = line.split("#")[0].strip()
                if ":" in line:
                    k, v = (x.strip() for x in line.split(":", 1))
                    if k in p:
                        p[k] = v if isinstance(p[k], str) else float(v)
    p["diffuse_scattering"] = "true"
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

    header = (("# u-blox M8T-class receiver fitted to UrbanNav TST (issue 19, item 3) by\n"
               "# tools/sim/calibrate_receiver.py on TOW %s (seed %d x %d; score segment %s).\n"
               "# Objective: KS(C/N0 LOS) + KS(C/N0 NLOS) + |dn|/n + (1 - Jaccard)" +
               (" + KS(NLOS error)\n#   + NLOS error median term + WLS term + 1-s C/N0 change term"
                if FULL else "") + ":\n"
              "#   fit %.3f (defaults %.3f), score %.3f (defaults %.3f).\n"
              "# Keys of a scenario's receiver: section; absent keys keep the presets' defaults.") %
              (a.fit, a.seed, a.seeds, a.score, best, r.score(DEFAULTS, a.fit), r.score(p, a.score),
               r.score(DEFAULTS, a.score)))
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(receiver_yaml(p, header))
    print("wrote %s" % a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
