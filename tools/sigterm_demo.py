#!/usr/bin/env python3
"""SIGTERM to a running `skyhook demo`: does it stop its simulator and free every port?

Usage: sigterm_demo.py SKYHOOK CONFIG   (run from the repository root)
Starts the demo (--json: progress on stderr) with CONFIG (its vehicle and motion-capture ports), waits for "vehicles
connected", finds its firmware-sim child in /proc, sends the demo SIGTERM, and reports how long
the demo took to exit, its status, whether the simulator still runs, and whether every UDP port
of CONFIG and the API's TCP port can be bound again.
"""
import os, re, signal, socket, subprocess, sys, tempfile, time, tomllib

skyhook, config = sys.argv[1], sys.argv[2]
with open(config, "rb") as f:
    cfg = tomllib.load(f)
udp = [v["listen"] for v in cfg["network"]["vehicles"]] + [v["remote"] for v in cfg["network"]["vehicles"]]
udp.append(cfg["mocap"]["listen"])
data = tempfile.mkdtemp(prefix="rel-sigterm-")
demo = subprocess.Popen([skyhook, "demo", "--config", config, "--bind", "127.0.0.1:0",
                         "--data-dir", data, "--exit-after", "--json"],
                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
api_port = None
t_start = time.monotonic()
for line in demo.stderr:
    m = re.search(r"http://127\.0\.0\.1:(\d+)", line)
    if m:
        api_port = int(m.group(1))
    if "vehicles connected" in line:
        break
else:
    sys.exit("the demo ended before its vehicles connected")

def children(pid):
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        return [int(p) for p in f.read().split()]

sims = [c for c in children(demo.pid) if "firmware-sim" in open(f"/proc/{c}/cmdline").read()]
print(f"demo pid {demo.pid}, its simulator {sims}, API port {api_port}, "
      f"connected {time.monotonic() - t_start:.1f} s after start")
t0 = time.monotonic()
demo.send_signal(signal.SIGTERM)
rest = demo.stderr.read()
status = demo.wait(timeout=30)
exit_s = time.monotonic() - t0

def running(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[1].split()[0] != "Z"
    except FileNotFoundError:
        return False

left = [p for p in sims if running(p)]
busy = []
for addr in udp:
    host, port = addr.rsplit(":", 1)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind((host, int(port)))
    except OSError as e:
        busy.append(f"udp {addr}: {e}")
    finally:
        s.close()
if api_port:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        s.bind(("127.0.0.1", api_port))
    except OSError as e:
        busy.append(f"tcp {api_port}: {e}")
    finally:
        s.close()
last = [l for l in rest.splitlines() if l.strip()][-1:] or [""]
print(f"SIGTERM: the demo exited after {exit_s * 1000:.0f} ms with status {status}: {last[0]!r}")
print(f"simulator still running: {left or 'none'}")
print(f"ports ({len(udp)} UDP + the API's TCP) that cannot be bound again: {busy or 'none'}")
sys.exit(1 if left or busy else 0)
