#!/usr/bin/python3
"""Loopback NTRIP caster for tests: answers like a real caster and records every connection.

One mountpoint with Basic credentials. A request for another mountpoint gets the source table
(NTRIP 1: "SOURCETABLE 200 OK"; NTRIP 2: "HTTP/1.1 200 OK" with Content-Type gnss/sourcetable),
wrong or missing credentials get "401 Unauthorized"; the right ones get the stream, which
--serve decides: "reset" sends a few bytes and resets the connection (RST), "idle" sends the
response header and then nothing, "rtcm" sends a byte every 100 ms.

Each connection is one JSON line in --events: CLOCK_MONOTONIC seconds, the request line and the
answer given. The listening port goes to --port-file once the socket is bound (--port 0 picks a
free one), so a test never races for a port.
"""
import argparse
import base64
import json
import os
import socket
import struct
import threading
import time

SOURCETABLE = (
    "STR;CANYON;Canyon;RTCM 3.3;1074(1),1084(1),1005(10);2;GPS+GLO;SNIP;HKG;22.30;114.18;0;0;"
    "sNTRIP;none;B;N;0;\r\nENDSOURCETABLE\r\n"
)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=0)
    ap.add_argument("--port-file", required=True)
    ap.add_argument("--events", required=True)
    ap.add_argument("--mountpoint", default="CANYON")
    ap.add_argument("--user", default="canyon")
    ap.add_argument("--password", default="s3cret")
    ap.add_argument("--serve", choices=["rtcm", "reset", "idle"], default="rtcm")
    a = ap.parse_args()

    expected_auth = "Basic " + base64.b64encode(f"{a.user}:{a.password}".encode()).decode()
    lock = threading.Lock()
    events = open(a.events, "a", buffering=1)

    def record(request, answer):
        with lock:
            events.write(json.dumps(
                {"t": time.clock_gettime(time.CLOCK_MONOTONIC), "request": request,
                 "answer": answer}, separators=(",", ":")) + "\n")

    def handle(conn):
        try:
            conn.settimeout(5.0)
            head = b""
            while b"\r\n\r\n" not in head and len(head) < 8192:
                b = conn.recv(1024)
                if not b:
                    break
                head += b
            lines = head.decode("latin-1").split("\r\n")
            request = lines[0]
            headers = {}
            for line in lines[1:]:
                if ":" in line:
                    k, v = line.split(":", 1)
                    headers[k.strip().lower()] = v.strip()
            v2 = "ntrip/2" in headers.get("ntrip-version", "").lower()
            parts = request.split(" ")
            mount = parts[1].lstrip("/") if len(parts) > 1 else ""
            if mount != a.mountpoint:
                record(request, "sourcetable")
                if v2:
                    body = SOURCETABLE.encode()
                    conn.sendall(b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\n"
                                 b"Content-Type: gnss/sourcetable\r\nContent-Length: " +
                                 str(len(body)).encode() + b"\r\nConnection: close\r\n\r\n" + body)
                else:
                    conn.sendall(b"SOURCETABLE 200 OK\r\n" + SOURCETABLE.encode())
                return
            if headers.get("authorization", "") != expected_auth:
                record(request, "401")
                conn.sendall(b"HTTP/1.1 401 Unauthorized\r\nWWW-Authenticate: Basic "
                             b"realm=\"/" + a.mountpoint.encode() + b"\"\r\n"
                             b"Content-Length: 0\r\nConnection: close\r\n\r\n")
                return
            record(request, a.serve)
            conn.sendall(b"HTTP/1.1 200 OK\r\nNtrip-Version: Ntrip/2.0\r\n"
                         b"Content-Type: gnss/data\r\n\r\n" if v2 else b"ICY 200 OK\r\n\r\n")
            if a.serve == "reset":
                conn.sendall(b"\x00" * 16)
                time.sleep(0.2)
                conn.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            elif a.serve == "idle":
                conn.settimeout(None)
                while conn.recv(1024):
                    pass
            else:
                while True:
                    conn.sendall(b"\x00")
                    time.sleep(0.1)
        except OSError:
            pass
        finally:
            conn.close()

    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", a.port))
    srv.listen(16)
    with open(a.port_file + ".tmp", "w") as f:
        f.write(str(srv.getsockname()[1]))
    os.rename(a.port_file + ".tmp", a.port_file)
    while True:
        conn, _ = srv.accept()
        threading.Thread(target=handle, args=(conn,), daemon=True).start()


if __name__ == "__main__":
    main()
