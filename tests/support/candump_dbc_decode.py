#!/usr/bin/python3
"""An independent DBC decoder for canyon's tests: reads a DBC file (BO_, SG_, VAL_) and a
`candump -L` log, prints one JSON object per frame:

  {"t":1719216582.1,"t_us":1719216582100000,"bus":"can0","id":768,
   "message":"CANYON_Position","signals":{"Latitude":35.1,...}}

Written from the DBC and candump format descriptions (Vector's DBC file format, can-utils
lib.c), sharing nothing with canyon's C++ reader (daemon/can_dbc.cc). Intel (@1) and Motorola
(@0) byte orders, signed (-) and unsigned (+) signals, plain and multiplexed (M / mN) signals.
Exit status 1 with a message naming the line for anything it cannot read.

Usage: candump_dbc_decode.py DBC LOG
"""
import json
import re
import sys

BO_RE = re.compile(r"^BO_\s+(\d+)\s+(\w+)\s*:\s*(\d+)\s+(\S+)")
SG_RE = re.compile(
    r"^\s*SG_\s+(\w+)\s*(M|m\d+)?\s*:\s*(\d+)\|(\d+)@([01])([+-])\s*"
    r"\(([^,]+),([^)]+)\)\s*\[([^|]+)\|([^\]]+)\]\s*\"([^\"]*)\"")
VAL_RE = re.compile(r"^VAL_\s+(\d+)\s+(\w+)\s+(.*);\s*$")
LOG_RE = re.compile(r"^\((\d+)\.(\d{6})\)\s+(\S+)\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)$")


def fail(msg):
    sys.stderr.write(msg + "\n")
    sys.exit(1)


def read_dbc(path):
    messages = {}
    current = None
    with open(path, encoding="utf-8", errors="replace") as f:
        for n, line in enumerate(f, 1):
            m = BO_RE.match(line)
            if m:
                raw_id = int(m.group(1))
                current = {"name": m.group(2), "length": int(m.group(3)), "signals": []}
                # Bit 31 marks an extended (29-bit) id in a DBC.
                messages[(raw_id & 0x1FFFFFFF, bool(raw_id & 0x80000000))] = current
                continue
            m = SG_RE.match(line)
            if m:
                if current is None:
                    fail(f"{path}:{n}: SG_ outside a BO_")
                mux = m.group(2)
                current["signals"].append({
                    "name": m.group(1),
                    "mux": mux,
                    "start": int(m.group(3)),
                    "length": int(m.group(4)),
                    "intel": m.group(5) == "1",
                    "signed": m.group(6) == "-",
                    "factor": float(m.group(7)),
                    "offset": float(m.group(8)),
                })
                continue
            if not line.startswith((" ", "\t")):
                current = None  # SG_ lines follow their BO_ line, indented
            m = VAL_RE.match(line)
            if m:
                pairs = re.findall(r"(-?\d+)\s+\"([^\"]*)\"", m.group(3))
                raw_id = int(m.group(1))
                msg = messages.get((raw_id & 0x1FFFFFFF, bool(raw_id & 0x80000000)))
                for s in (msg or {"signals": []})["signals"]:
                    if s["name"] == m.group(2):
                        s["values"] = {int(v): t for v, t in pairs}
    return messages


def raw_value(sig, data):
    """The signal's raw integer from the payload bytes."""
    if sig["intel"]:
        # Little endian: bit i of the signal is payload bit start + i (bit 0 = byte 0's LSB).
        value = 0
        for i in range(sig["length"]):
            bit = sig["start"] + i
            if bit // 8 >= len(data):
                return None
            value |= ((data[bit // 8] >> (bit % 8)) & 1) << i
    else:
        # Big endian: start is the MSB; walk down within a byte, then to the next byte's bit 7.
        value = 0
        bit = sig["start"]
        for _ in range(sig["length"]):
            if bit // 8 >= len(data):
                return None
            value = (value << 1) | ((data[bit // 8] >> (bit % 8)) & 1)
            bit = bit - 1 if bit % 8 != 0 else bit + 15
    if sig["signed"] and value & (1 << (sig["length"] - 1)):
        value -= 1 << sig["length"]
    return value


def decode(messages, can_id, extended, data):
    msg = messages.get((can_id, extended))
    if msg is None:
        return None, {}
    selector = None
    for s in msg["signals"]:
        if s["mux"] == "M":
            selector = raw_value(s, data)
    out = {}
    for s in msg["signals"]:
        if s["mux"] and s["mux"] != "M" and int(s["mux"][1:]) != selector:
            continue
        raw = raw_value(s, data)
        if raw is not None:
            out[s["name"]] = raw * s["factor"] + s["offset"]
    return msg["name"], out


def main():
    if len(sys.argv) != 3:
        fail("usage: candump_dbc_decode.py DBC LOG")
    messages = read_dbc(sys.argv[1])
    with open(sys.argv[2], encoding="ascii", errors="replace") as f:
        for n, line in enumerate(f, 1):
            line = line.rstrip("\n")
            m = LOG_RE.match(line)
            if not m:
                fail(f"{sys.argv[2]}:{n}: not a candump -L data frame: {line!r}")
            ident = m.group(4)
            if len(ident) not in (3, 8) or len(m.group(5)) % 2:
                fail(f"{sys.argv[2]}:{n}: bad id or payload: {line!r}")
            data = bytes.fromhex(m.group(5))
            name, signals = decode(messages, int(ident, 16) & 0x1FFFFFFF, len(ident) == 8, data)
            print(json.dumps({
                "t": int(m.group(1)) + int(m.group(2)) * 1e-6,
                "t_us": int(m.group(1)) * 1000000 + int(m.group(2)),
                "bus": m.group(3),
                "id": int(ident, 16),
                "message": name,
                "signals": signals,
            }, separators=(",", ":")))


if __name__ == "__main__":
    main()
