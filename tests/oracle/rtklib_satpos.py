#!/usr/bin/env python3
# Independent broadcast satellite position/clock oracle: a Python transliteration of RTKLIB.
"""Broadcast-ephemeris satellite positions and clocks, computed the RTKLIB way.

Usage:
    rtklib_satpos.py NAVFILE [NAVFILE ...] --times FILE
    rtklib_satpos.py NAVFILE [NAVFILE ...] --check-trace RNX2RTKP_TRACE

The times file has one query per line, `SAT WEEK TOW` (RINEX 3 satellite id G/R/E/C/J, GPS week,
GPST seconds of week of the signal transmission time); blank lines and lines starting with '#'
are ignored. A query line may add `TOE_WEEK TOE_TOW [IODE [CODE]]` to force the ephemeris instead of
RTKLIB's selection: the record of that satellite whose RTKLIB toe (GPST) is within 1 ms of the
given one (and, when given and >= 0, with that IODE and CODE); NONE when RTKLIB has no such
record. For every query one line is printed:

    SAT WEEK TOW X Y Z CLK_S TOE_WEEK TOE_TOW IODE CODE VX VY VZ
    SAT WEEK TOW NONE                        (no ephemeris within RTKLIB's validity window)

X Y Z in metres (ECEF, %.4f), CLK_S the satellite clock bias in seconds (%.15e, relativistic
eccentricity term included, TGD/BGD excluded), TOE_WEEK TOE_TOW the GPST toe of the ephemeris
used, IODE the issue of data RTKLIB stores (IODE/IODnav/AODE; GLONASS: tb index), CODE the
RINEX "codes on L2" / Galileo data-sources word (GLONASS: frequency channel), VX VY VZ the
velocity in m/s by RTKLIB's 1 ms finite difference (%.6f). WEEK and TOW are echoed verbatim.

Only the Python standard library is used (no numpy), so any python3 >= 3.6 runs it.

Self-check against the RTKLIB binaries (Debian package rtklib, 2.4.3 b34):
    rnx2rtkp -p 0 -x 4 -sys G,R,E,C,J -o out.pos OBS NAV... ;
    rtklib_satpos.py NAV... --check-trace out.pos.trace
re-computes every `satposs` trace line (sat, transmission time, rs, dts) and prints the largest
differences per system. On the four shared-data sets (tokyo rover.nav + rover.obs, HKSC 2019 and
2020, Berlin brdc) it agreed to <= 2.4 mm and <= 0.5 ps on G R E C (incl. GEO C01-C05) J, which
is the trace's print resolution (mm, 1 us time tag, ps). Lines > 5 cm apart are counted as
selection differences: b34 selects with the receive time (not the transmission time), and its
Galileo seleph takes only I/NAV records with toe < t, which the b12 rules used here do not.

Provenance. Each function follows RTKLIB by T. Takasu (BSD-2-Clause), github.com/tomojitakasu/RTKLIB:
  * src/ephemeris.c @ 15cb2c403319a5b2a6b9a8cd8a6ae2a2491194c7 (ephemeris.c rev 1.11, 2015/08/26):
      eph2pos(), eph2clk() [kept for reference; satposs() uses it only to estimate the
      transmission time, which here is given], geph2pos(), geph2clk(), deq(), glorbit(),
      seleph(), selgeph(), ephpos() (velocity by 1 ms finite difference), and the constants
      MU_GPS/MU_GLO/MU_GAL/MU_CMP, J2_GLO, RE_GLO, OMGE_GLO/OMGE_GAL/OMGE_CMP, SIN_5/COS_5,
      TSTEP=60 s, RTOL_KEPLER=1e-13, MAX_ITER_KEPLER=30.
      One deliberate extension: BeiDou GEO is prn<=5 || prn>=59 (BDS-3 GEOs C59-C63), as in
      RTKLIB 2.4.3 b34 eph2pos(); the 2.4.2/b12 code tests prn<=5 only. No data set used here
      has C59+ so the two rules agree on them.
  * src/rtklib.h @ 00a514e8625a18af6d58a502d7f5118877f97ba1 (2.4.3 b12): MAXDTOE=7200,
      MAXDTOE_QZS=7200, MAXDTOE_GAL=10800, MAXDTOE_CMP=21600, MAXDTOE_GLO=1800 (s), CLIGHT,
      OMGE=7.2921151467e-5.
  * src/rinex.c @ 0222e5c9f8217a70d9b9ad62635915785ed6d87d: readrnxh() (version, file type,
      system), readrnxnavb() (satellite field, sp=3/4 column offset, toc via str2time, 19-char
      fields), decode_eph() (BDS toc/toe BDT->GPST, adjweek of toe to toc), decode_geph() (toc
      rounded to 15 min in UTC, toe=utc2gpst(toc), taun=-data[0], iode from tb).
  * src/rtkcmn.c (2.4.3): str2num() ('D' exponent), str2time() (2-digit years), epoch2time(),
      gpst2time(), time2gpst(), bdt2time(), bdt2gpst() (+14 s), utc2gpst() with the leaps[]
      table (last entry 2017-01-01, GPST-UTC=18 s), timeadd(), timediff(), adjweek().
Not reproduced: uniqnav()/uniqeph() de-duplication (records are kept in file order; seleph()'s
`t<=tmin` then prefers the last of equally distant ones), RTKLIB's MAXPRN limits (all PRNs are
accepted), SBAS, IRNSS, SSR/precise products.
"""

import math
import re
import sys

# ---- constants (rtklib.h, ephemeris.c) ----------------------------------------------------
CLIGHT = 299792458.0
OMGE = 7.2921151467e-5
RE_GLO = 6378136.0
MU_GPS = 3.9860050e14
MU_GLO = 3.9860044e14
MU_GAL = 3.986004418e14
MU_CMP = 3.986004418e14
J2_GLO = 1.0826257e-3
OMGE_GLO = 7.292115e-5
OMGE_GAL = 7.2921151467e-5
OMGE_CMP = 7.292115e-5
SIN_5 = -0.0871557427476582
COS_5 = 0.9961946980917456
TSTEP = 60.0
RTOL_KEPLER = 1e-13
MAX_ITER_KEPLER = 30
MAXDTOE = 7200.0
MAXDTOE_QZS = 7200.0
MAXDTOE_GAL = 10800.0
MAXDTOE_CMP = 21600.0
MAXDTOE_GLO = 1800.0

# leaps[] of rtkcmn.c: {y,m,d,h,m,s,utc-gpst}
LEAPS = [
    (2017, 1, 1, 0, 0, 0, -18), (2015, 7, 1, 0, 0, 0, -17), (2012, 7, 1, 0, 0, 0, -16),
    (2009, 1, 1, 0, 0, 0, -15), (2006, 1, 1, 0, 0, 0, -14), (1999, 1, 1, 0, 0, 0, -13),
    (1997, 7, 1, 0, 0, 0, -12), (1996, 1, 1, 0, 0, 0, -11), (1994, 7, 1, 0, 0, 0, -10),
    (1993, 7, 1, 0, 0, 0, -9), (1992, 7, 1, 0, 0, 0, -8), (1991, 1, 1, 0, 0, 0, -7),
    (1990, 1, 1, 0, 0, 0, -6), (1988, 1, 1, 0, 0, 0, -5), (1985, 7, 1, 0, 0, 0, -4),
    (1983, 7, 1, 0, 0, 0, -3), (1982, 7, 1, 0, 0, 0, -2), (1981, 7, 1, 0, 0, 0, -1),
]


# ---- time (rtkcmn.c): gtime_t = integer seconds + fraction -----------------------------------
class GTime(object):
    __slots__ = ("time", "sec")

    def __init__(self, time=0, sec=0.0):
        self.time = time
        self.sec = sec


def epoch2time(ep):
    doy = [1, 32, 60, 91, 121, 152, 182, 213, 244, 274, 305, 335]
    year, mon, day = int(ep[0]), int(ep[1]), int(ep[2])
    if year < 1970 or year > 2099 or mon < 1 or mon > 12:
        return GTime()
    days = ((year - 1970) * 365 + (year - 1969) // 4 + doy[mon - 1] + day - 2 +
            (1 if (year % 4 == 0 and mon >= 3) else 0))
    sec = int(math.floor(ep[5]))
    return GTime(days * 86400 + int(ep[3]) * 3600 + int(ep[4]) * 60 + sec, ep[5] - sec)


GPST0 = epoch2time((1980, 1, 6, 0, 0, 0))
BDT0 = epoch2time((2006, 1, 1, 0, 0, 0))


def timediff(t1, t2):
    return float(t1.time - t2.time) + t1.sec - t2.sec


def timeadd(t, sec):
    s = t.sec + sec
    tt = math.floor(s)
    return GTime(t.time + int(tt), s - tt)


def _c_int(x):  # C (int) cast: truncation toward zero
    return int(x)


def gpst2time(week, sec):
    if sec < -1e9 or sec > 1e9:
        sec = 0.0
    return GTime(GPST0.time + 86400 * 7 * week + _c_int(sec), sec - _c_int(sec))


def time2gpst(t):
    sec = t.time - GPST0.time
    w = _c_int(sec / (86400 * 7))
    return w, float(sec - w * 86400 * 7) + t.sec


def bdt2time(week, sec):
    if sec < -1e9 or sec > 1e9:
        sec = 0.0
    return GTime(BDT0.time + 86400 * 7 * week + _c_int(sec), sec - _c_int(sec))


def bdt2gpst(t):
    return timeadd(t, 14.0)


def utc2gpst(t):
    for lp in LEAPS:
        if timediff(t, epoch2time(lp)) >= 0.0:
            return timeadd(t, -lp[6])
    return t


def adjweek(t, t0):
    tt = timediff(t, t0)
    if tt < -302400.0:
        return timeadd(t, 604800.0)
    if tt > 302400.0:
        return timeadd(t, -604800.0)
    return t


_NUM_RE = re.compile(r"\s*([+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?)")


def str2num(s, i, n):
    """rtkcmn.c str2num(): n chars from i, 'd'/'D' -> 'E', sscanf("%lf") prefix, else 0."""
    if i < 0 or len(s) < i:
        return 0.0
    sub = s[i:i + n].replace("d", "E").replace("D", "E")
    m = _NUM_RE.match(sub)
    return float(m.group(1)) if m else 0.0


def str2time(s, i, n):
    if i < 0 or len(s) < i:
        return None
    parts = s[i:i + n].split()
    if len(parts) < 6:
        return None
    try:
        ep = [float(p) for p in parts[:6]]
    except ValueError:
        return None
    if ep[0] < 100.0:
        ep[0] += 2000.0 if ep[0] < 80.0 else 1900.0
    return epoch2time(ep)


# ---- satellites ---------------------------------------------------------------------------
def satid(sysc, prn):
    return "%c%02d" % (sysc, prn)


def satid2sys_prn(s):
    """RINEX 3 id ("G05", "E 7", "C14") -> (letter, prn); None if unsupported."""
    s = s.strip()
    if len(s) < 2 or s[0] not in "GRECJ":
        return None
    try:
        prn = int(s[1:])
    except ValueError:
        return None
    if s[0] == "J" and prn >= 193:
        prn -= 192
    return s[0], prn


# ---- RINEX nav reading (rinex.c readrnxh / readrnxnavb / decode_eph / decode_geph) ------------
class Eph(object):
    pass


class Geph(object):
    pass


def decode_eph(ver, sysc, prn, toc, data):
    eph = Eph()
    eph.sys, eph.prn = sysc, prn
    eph.toc = toc
    eph.f0, eph.f1, eph.f2 = data[0], data[1], data[2]
    eph.A = data[10] * data[10]
    eph.e = data[8]
    eph.i0 = data[15]
    eph.OMG0 = data[13]
    eph.omg = data[17]
    eph.M0 = data[6]
    eph.deln = data[5]
    eph.OMGd = data[18]
    eph.idot = data[19]
    eph.crc = data[16]
    eph.crs = data[4]
    eph.cuc = data[7]
    eph.cus = data[9]
    eph.cic = data[12]
    eph.cis = data[14]
    eph.iode = _c_int(data[3])
    eph.toes = data[11]
    eph.week = _c_int(data[21])
    eph.code = 0
    if sysc in "GJ":
        eph.toe = adjweek(gpst2time(eph.week, data[11]), toc)
        eph.code = _c_int(data[20])
        eph.svh = _c_int(data[24])
    elif sysc == "E":
        eph.toe = adjweek(gpst2time(eph.week, data[11]), toc)
        eph.code = _c_int(data[20])  # data sources
        eph.svh = _c_int(data[24])
    elif sysc == "C":
        eph.toc = bdt2gpst(toc)  # bdt -> gpst
        eph.toe = bdt2gpst(bdt2time(eph.week, data[11]))
        eph.toe = adjweek(eph.toe, toc)
        eph.svh = _c_int(data[24])
    else:
        return None
    return eph


def decode_geph(ver, prn, toc, data):
    geph = Geph()
    geph.sys, geph.prn = "R", prn
    # toc rounded by 15 min in utc
    week, tow = time2gpst(toc)
    toc = gpst2time(week, math.floor((tow + 450.0) / 900.0) * 900)
    geph.toe = utc2gpst(toc)
    geph.iode = _c_int(math.fmod(tow + 10800.0, 86400.0) / 900.0 + 0.5)
    geph.taun = -data[0]  # -taun
    geph.gamn = data[1]
    geph.pos = [data[3] * 1e3, data[7] * 1e3, data[11] * 1e3]
    geph.vel = [data[4] * 1e3, data[8] * 1e3, data[12] * 1e3]
    geph.acc = [data[5] * 1e3, data[9] * 1e3, data[13] * 1e3]
    geph.svh = _c_int(data[6])
    geph.frq = _c_int(data[10])
    if geph.frq > 128:
        geph.frq -= 256
    geph.code = geph.frq
    return geph


def read_rinex_nav(path, ephs, gephs):
    with open(path, "r", errors="replace") as fp:
        lines = fp.read().splitlines()
    ver, ftype, fsys = 2.10, " ", "G"
    k = 0
    for k, buff in enumerate(lines):
        label = buff[60:]
        if "RINEX VERSION / TYPE" in label:
            ver = str2num(buff, 0, 9)
            ftype = buff[20:21]
            if ver >= 3.0:
                fsys = buff[40:41] or "G"
            elif ftype == "N":
                fsys = "G"
            elif ftype == "G":
                fsys = "R"
            elif ftype in ("L", "E"):
                fsys = "E"
            elif ftype in ("J", "Q"):
                fsys = "J"
            elif ftype in ("C", "F", "B"):
                fsys = "C"
            elif ftype == "H":
                fsys = "S"
        if "END OF HEADER" in label:
            break
    body = lines[k + 1:]
    i = 0
    data = []
    sysc, prn, toc, sp = "G", 0, None, 3
    for buff in body:
        if i == 0:
            if not buff.strip():
                continue
            if ver >= 3.0 or fsys in ("E", "J"):
                sp_ = satid2sys_prn(buff[0:3])
                sp = 4
                if sp_ is None:  # SBAS, IRNSS, unknown: skipped, but sized as RTKLIB does
                    sysc, prn = ("S" if buff[0:1] == "S" else "?"), 0
                else:
                    sysc, prn = sp_
            else:
                prn = _c_int(str2num(buff, 0, 2))
                sysc = fsys
                sp = 3
                if sysc == "G" and 93 <= prn <= 97:
                    sysc, prn = "J", prn + 100 - 192
            toc = str2time(buff, sp, 19)
            if toc is None:
                i = 0
                continue
            data = [str2num(buff, sp + 19 + 19 * j, 19) for j in range(3)]
            i = 3
        else:
            data.extend(str2num(buff, sp + 19 * j, 19) for j in range(4))
            i += 4
            if sysc == "R" and i >= 15:
                gephs.append(decode_geph(ver, prn, toc, data))
                i = 0
            elif sysc == "S" and i >= 15:
                i = 0
            elif i >= 31:
                if sysc in "GECJ":
                    eph = decode_eph(ver, sysc, prn, toc, data)
                    if eph is not None:
                        ephs.append(eph)
                i = 0


# ---- orbits and clocks (ephemeris.c) ---------------------------------------------------------
def eph2clk(time, eph):
    t = timediff(time, eph.toc)
    for _ in range(2):
        t -= eph.f0 + eph.f1 * t + eph.f2 * t * t
    return eph.f0 + eph.f1 * t + eph.f2 * t * t


def eph2pos(time, eph):
    if eph.A <= 0.0:
        return [0.0, 0.0, 0.0], 0.0
    tk = timediff(time, eph.toe)
    if eph.sys == "E":
        mu, omge = MU_GAL, OMGE_GAL
    elif eph.sys == "C":
        mu, omge = MU_CMP, OMGE_CMP
    else:
        mu, omge = MU_GPS, OMGE
    M = eph.M0 + (math.sqrt(mu / (eph.A * eph.A * eph.A)) + eph.deln) * tk
    E, Ek, n = M, 0.0, 0
    while abs(E - Ek) > RTOL_KEPLER and n < MAX_ITER_KEPLER:
        Ek = E
        E -= (E - eph.e * math.sin(E) - M) / (1.0 - eph.e * math.cos(E))
        n += 1
    if n >= MAX_ITER_KEPLER:
        return None
    sinE, cosE = math.sin(E), math.cos(E)
    u = math.atan2(math.sqrt(1.0 - eph.e * eph.e) * sinE, cosE - eph.e) + eph.omg
    r = eph.A * (1.0 - eph.e * cosE)
    i = eph.i0 + eph.idot * tk
    sin2u, cos2u = math.sin(2.0 * u), math.cos(2.0 * u)
    u += eph.cus * sin2u + eph.cuc * cos2u
    r += eph.crs * sin2u + eph.crc * cos2u
    i += eph.cis * sin2u + eph.cic * cos2u
    x, y, cosi = r * math.cos(u), r * math.sin(u), math.cos(i)
    if eph.sys == "C" and (eph.prn <= 5 or eph.prn >= 59):  # beidou geo
        O = eph.OMG0 + eph.OMGd * tk - omge * eph.toes
        sinO, cosO = math.sin(O), math.cos(O)
        xg = x * cosO - y * cosi * sinO
        yg = x * sinO + y * cosi * cosO
        zg = y * math.sin(i)
        sino, coso = math.sin(omge * tk), math.cos(omge * tk)
        rs = [xg * coso + yg * sino * COS_5 + zg * sino * SIN_5,
              -xg * sino + yg * coso * COS_5 + zg * coso * SIN_5,
              -yg * SIN_5 + zg * COS_5]
    else:
        O = eph.OMG0 + (eph.OMGd - omge) * tk - omge * eph.toes
        sinO, cosO = math.sin(O), math.cos(O)
        rs = [x * cosO - y * cosi * sinO, x * sinO + y * cosi * cosO, y * math.sin(i)]
    tk = timediff(time, eph.toc)
    dts = eph.f0 + eph.f1 * tk + eph.f2 * tk * tk
    dts -= 2.0 * math.sqrt(mu * eph.A) * eph.e * sinE / (CLIGHT * CLIGHT)  # relativity
    return rs, dts


def _deq(x, acc):
    r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    r3 = r2 * math.sqrt(r2)
    omg2 = OMGE_GLO * OMGE_GLO
    if r2 <= 0.0:
        return [0.0] * 6
    a = 1.5 * J2_GLO * MU_GLO * RE_GLO * RE_GLO / r2 / r3
    b = 5.0 * x[2] * x[2] / r2
    c = -MU_GLO / r3 - a * (1.0 - b)
    return [x[3], x[4], x[5],
            (c + omg2) * x[0] + 2.0 * OMGE_GLO * x[4] + acc[0],
            (c + omg2) * x[1] - 2.0 * OMGE_GLO * x[3] + acc[1],
            (c - 2.0 * a) * x[2] + acc[2]]


def _glorbit(t, x, acc):
    k1 = _deq(x, acc)
    w = [x[i] + k1[i] * t / 2.0 for i in range(6)]
    k2 = _deq(w, acc)
    w = [x[i] + k2[i] * t / 2.0 for i in range(6)]
    k3 = _deq(w, acc)
    w = [x[i] + k3[i] * t for i in range(6)]
    k4 = _deq(w, acc)
    for i in range(6):
        x[i] += (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) * t / 6.0


def geph2clk(time, geph):
    t = timediff(time, geph.toe)
    for _ in range(2):
        t -= -geph.taun + geph.gamn * t
    return -geph.taun + geph.gamn * t


def geph2pos(time, geph):
    t = timediff(time, geph.toe)
    dts = -geph.taun + geph.gamn * t
    x = list(geph.pos) + list(geph.vel)
    tt = -TSTEP if t < 0.0 else TSTEP
    while abs(t) > 1e-9:
        if abs(t) < TSTEP:
            tt = t
        _glorbit(tt, x, geph.acc)
        t -= tt
    return x[0:3], dts


def seleph(time, sysc, prn, ephs, iode=-1):
    tmax = {"J": MAXDTOE_QZS, "E": MAXDTOE_GAL, "C": MAXDTOE_CMP}.get(sysc, MAXDTOE) + 1.0
    tmin = tmax + 1.0
    sel = None
    for eph in ephs:
        if eph.sys != sysc or eph.prn != prn:
            continue
        if iode >= 0 and eph.iode != iode:
            continue
        t = abs(timediff(eph.toe, time))
        if t > tmax:
            continue
        if iode >= 0:
            return eph
        if t <= tmin:
            sel, tmin = eph, t
    return sel


def selgeph(time, prn, gephs, iode=-1):
    tmax = MAXDTOE_GLO
    tmin = tmax + 1.0
    sel = None
    for geph in gephs:
        if geph.prn != prn:
            continue
        if iode >= 0 and geph.iode != iode:
            continue
        t = abs(timediff(geph.toe, time))
        if t > tmax:
            continue
        if iode >= 0:
            return geph
        if t <= tmin:
            sel, tmin = geph, t
    return sel


def forced(recs, toe, iode, code):
    """The last record (file order, as seleph's t<=tmin) with this toe [, iode, code]."""
    sel = None
    for e in recs:
        if abs(timediff(e.toe, toe)) > 1e-3:
            continue
        if iode >= 0 and e.iode != iode:
            continue
        if code >= 0 and e.code != code:
            continue
        sel = e
    return sel


def ephpos(time, sysc, prn, ephs_by_sat, gephs_by_sat, force=None):
    """ephemeris.c ephpos(): position, clock, velocity (1 ms finite difference), record."""
    tt = 1e-3
    key = (sysc, prn)
    if force is not None:
        recs = (gephs_by_sat if sysc == "R" else ephs_by_sat).get(key, [])
        e = forced(recs, force[0], force[1], force[2])
        if e is None:
            return None
    if sysc == "R":
        if force is None:
            e = selgeph(time, prn, gephs_by_sat.get(key, []))
        if e is None:
            return None
        rs, dts = geph2pos(time, e)
        rst, _ = geph2pos(timeadd(time, tt), e)
    else:
        if force is None:
            e = seleph(time, sysc, prn, ephs_by_sat.get(key, []))
        if e is None:
            return None
        r0 = eph2pos(time, e)
        r1 = eph2pos(timeadd(time, tt), e)
        if r0 is None or r1 is None:
            return None
        rs, dts = r0
        rst = r1[0]
    vel = [(rst[i] - rs[i]) / tt for i in range(3)]
    return rs, dts, vel, e


def _satno_b34(n):
    """RTKLIB 2.4.3 b34 satellite number (all systems enabled) -> (letter, prn)."""
    for letter, lo, cnt in (("G", 1, 32), ("R", 33, 27), ("E", 60, 36), ("J", 96, 10),
                            ("C", 106, 63), ("I", 169, 14)):
        if lo <= n < lo + cnt:
            return letter, n - lo + 1
    return None


def check_trace(trace_path, ephs_by_sat, gephs_by_sat):
    pat = re.compile(r"^4 (\d+)/(\d+)/(\d+) (\d+):(\d+):([\d.]+) sat=\s*(\d+) "
                     r"rs=\s*(\S+)\s+(\S+)\s+(\S+) dts=\s*(\S+)")
    stats = {}
    with open(trace_path, "r", errors="replace") as fp:
        for line in fp:
            m = pat.match(line)
            if not m:
                continue
            sp_ = _satno_b34(int(m.group(7)))
            rs_t = [float(m.group(i)) for i in (8, 9, 10)]
            if sp_ is None or sp_[0] == "I" or rs_t == [0.0, 0.0, 0.0]:
                continue
            t = epoch2time([float(m.group(i)) for i in range(1, 7)])
            s = stats.setdefault(sp_[0], [0, 0.0, 0.0, 0, 0])
            res = ephpos(t, sp_[0], sp_[1], ephs_by_sat, gephs_by_sat)
            if res is None:
                s[3] += 1
                continue
            d = math.sqrt(sum((a - b) ** 2 for a, b in zip(res[0], rs_t)))
            if d > 0.05:
                s[4] += 1
                continue
            s[0] += 1
            s[1] = max(s[1], d)
            s[2] = max(s[2], abs(res[1] - float(m.group(11)) * 1e-9))
    for k in sorted(stats):
        s = stats[k]
        print("%s compared %6d max pos %.4f m max clk %.4f ns | none %d | >5 cm (selection) %d" %
              (k, s[0], s[1], s[2] * 1e9, s[3], s[4]))
    return 0


def main(argv):
    navs, times_file, trace = [], None, None
    args = list(argv[1:])
    while args:
        a = args.pop(0)
        if a == "--times":
            if not args:
                sys.stderr.write("--times needs a file\n")
                return 2
            times_file = args.pop(0)
        elif a.startswith("--times="):
            times_file = a[len("--times="):]
        elif a == "--check-trace" and args:
            trace = args.pop(0)
        else:
            navs.append(a)
    if not navs or (times_file is None and trace is None):
        sys.stderr.write(__doc__.split("\n\n")[1] + "\n")
        return 2
    ephs, gephs = [], []
    for path in navs:
        read_rinex_nav(path, ephs, gephs)
    ephs_by_sat, gephs_by_sat = {}, {}
    for e in ephs:
        ephs_by_sat.setdefault((e.sys, e.prn), []).append(e)
    for g in gephs:
        gephs_by_sat.setdefault(("R", g.prn), []).append(g)
    if trace is not None:
        return check_trace(trace, ephs_by_sat, gephs_by_sat)
    out = []
    with open(times_file, "r") as fp:
        for line in fp:
            f = line.split()
            if not f or f[0].startswith("#"):
                continue
            if len(f) < 3:
                sys.stderr.write("bad query line: %s" % line)
                return 2
            sp_ = satid2sys_prn(f[0])
            res = None
            force = None
            if len(f) >= 5:
                force = (gpst2time(int(f[3]), float(f[4])), int(f[5]) if len(f) > 5 else -1,
                         int(f[6]) if len(f) > 6 else -1)
            if sp_ is not None:
                res = ephpos(gpst2time(int(f[1]), float(f[2])), sp_[0], sp_[1], ephs_by_sat,
                             gephs_by_sat, force)
            if res is None:
                out.append("%s %s %s NONE" % (f[0], f[1], f[2]))
                continue
            rs, dts, vel, e = res
            tw, tt = time2gpst(e.toe)
            out.append("%s %s %s %.4f %.4f %.4f %.15e %d %.3f %d %d %.6f %.6f %.6f" %
                       (f[0], f[1], f[2], rs[0], rs[1], rs[2], dts, tw, tt, e.iode, e.code,
                        vel[0], vel[1], vel[2]))
    sys.stdout.write("\n".join(out) + ("\n" if out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
