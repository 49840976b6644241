#!/usr/bin/env python3
"""Hold N partial-header connections against `skyhook serve`, record when each is closed.

Usage: partial_headers.py SKYHOOK CONFIG N
Starts `SKYHOOK serve --config CONFIG --bind 127.0.0.1:0`, reads the URL it prints, opens N TCP
connections that each send half a request head, checks /api/v1/health answers while they are
held, and prints when the server closed them (seconds after opening) and the configured timeout.
"""
import os, re, select, signal, socket, subprocess, sys, tempfile, time, urllib.request

skyhook, config, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
data = tempfile.mkdtemp(prefix="rel-serve-")
proc = subprocess.Popen([skyhook, "serve", "--config", config, "--bind", "127.0.0.1:0",
                         "--data-dir", data], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                        text=True)
url = None
deadline = time.time() + 60
while url is None and time.time() < deadline:
    line = proc.stdout.readline()
    if not line:
        break
    m = re.search(r"http://127\.0\.0\.1:(\d+)", line)
    if m:
        url, port = m.group(0), int(m.group(1))
if url is None:
    proc.kill()
    sys.exit("no URL printed")
socks = []
for _ in range(n):
    s = socket.create_connection(("127.0.0.1", port))
    s.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Partial: ")
    socks.append((s, time.monotonic()))
t0 = time.monotonic()
health = urllib.request.urlopen(f"http://127.0.0.1:{port}/api/v1/health", timeout=5).status
health_s = time.monotonic() - t0
closed = {}
open_ = {s.fileno(): (s, t) for s, t in socks}
while open_ and time.monotonic() - t0 < 60:
    r, _, _ = select.select([s for s, _ in open_.values()], [], [], 1.0)
    now = time.monotonic()
    for s in r:
        if s.recv(4096) == b"":
            fd = s.fileno()
            closed[fd] = now - open_[fd][1]
            del open_[fd]
            s.close()
proc.send_signal(signal.SIGTERM)
proc.wait(timeout=10)
ts = sorted(closed.values())
print(f"{n} partial-header connections: {len(ts)} closed by the server, {len(open_)} still open after 60 s")
if ts:
    print(f"closed {ts[0]:.2f} to {ts[-1]:.2f} s after opening (median {ts[len(ts)//2]:.2f} s)")
print(f"/api/v1/health while they were held: {health} in {health_s*1000:.0f} ms")
print(f"serve exited with {proc.returncode}")
