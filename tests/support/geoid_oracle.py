#!/usr/bin/python3
"""Independent readings of a GTX geoid grid for tests/unit/geoid_test.cc.

    geoid_oracle.py GTX < points      (one "lat lon" per line, degrees)

Prints the header as read with struct ("header lat0 lon0 dlat dlon rows cols"), then per point
one line "lat lon node proj bilinear": node is the stored float of the nearest grid node as a
decimal that round-trips (repr), proj is the undulation PROJ's vgridshift interpolates there
(libproj through ctypes; "none" when libproj is not installed) and bilinear this script's own
bilinear interpolation with longitude wrap. None of them shares code with canyon.
"""
import ctypes
import ctypes.util
import math
import struct
import sys


def read_gtx(path):
    with open(path, "rb") as f:
        data = f.read()
    lat0, lon0, dlat, dlon = struct.unpack(">4d", data[:32])
    rows, cols = struct.unpack(">2i", data[32:40])
    values = struct.unpack(">%df" % (rows * cols), data[40:40 + 4 * rows * cols])
    return lat0, lon0, dlat, dlon, rows, cols, values


def bilinear(lat0, lon0, dlat, dlon, rows, cols, values, lat, lon):
    y = (lat - lat0) / dlat
    x = ((lon - lon0) % 360.0) / dlon
    i = min(int(math.floor(y)), rows - 2)
    j = int(math.floor(x)) % cols
    fy, fx = y - i, x - math.floor(x)
    j1 = (j + 1) % cols  # a global grid: the column after the last is the first

    def v(r, c):
        return values[r * cols + c]

    south = (1 - fx) * v(i, j) + fx * v(i, j1)
    north = (1 - fx) * v(i + 1, j) + fx * v(i + 1, j1)
    return (1 - fy) * south + fy * north


class PjCoord(ctypes.Structure):
    _fields_ = [("v", ctypes.c_double * 4)]


def proj_vgridshift(path):
    name = ctypes.util.find_library("proj")
    if name is None:
        return None
    lib = ctypes.CDLL(name)
    lib.proj_create.restype = ctypes.c_void_p
    lib.proj_create.argtypes = [ctypes.c_void_p, ctypes.c_char_p]
    lib.proj_trans.restype = PjCoord
    lib.proj_trans.argtypes = [ctypes.c_void_p, ctypes.c_int, PjCoord]
    # multiplier=1: z_out = z_in + N, so z_in = 0 gives N itself.
    definition = ("+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
                  "+step +proj=vgridshift +grids=%s +multiplier=1" % path)
    pj = lib.proj_create(None, definition.encode())
    if not pj:
        return None

    def undulation(lat, lon):
        c = PjCoord()
        c.v[0], c.v[1], c.v[2], c.v[3] = lon, lat, 0.0, 0.0
        return lib.proj_trans(pj, 1, c).v[2]  # PJ_FWD

    return undulation


def main():
    path = sys.argv[1]
    lat0, lon0, dlat, dlon, rows, cols, values = read_gtx(path)
    print("header %r %r %r %r %d %d" % (lat0, lon0, dlat, dlon, rows, cols))
    proj = proj_vgridshift(path)
    for line in sys.stdin:
        if not line.strip():
            continue
        lat, lon = (float(x) for x in line.split())
        row = min(max(int(round((lat - lat0) / dlat)), 0), rows - 1)
        col = int(round(((lon - lon0) % 360.0) / dlon)) % cols
        node = values[row * cols + col]
        n = proj(lat, lon) if proj else None
        print("%r %r %r %s %r" % (lat, lon, node, "none" if n is None else repr(n),
                                  bilinear(lat0, lon0, dlat, dlon, rows, cols, values, lat, lon)))


if __name__ == "__main__":
    main()
