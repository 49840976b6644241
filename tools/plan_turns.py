#!/usr/bin/env python3
"""Does a long plan block a short one? (docs/RELIABILITY.md, "Plans as jobs").

Against a running `skyhook serve` (token in $SKYHOOK_TOKEN): uploads the circle and the 120 deg
turn, submits a long plan of the circle (100000 samples per pose), waits until it is running,
then submits a short plan of the turn (300 samples) and prints how long the short one took and
how long the long one took in all. Works with plans as jobs (202, polled until final) and with a
server that plans synchronously (201 after planning: the long plan is then sent from a thread).

    python3 tools/plan_turns.py http://127.0.0.1:8080
"""

import json
import os
import sys
import threading
import time
import urllib.request

BASE = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
TOKEN = os.environ["SKYHOOK_TOKEN"]


def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(BASE + path, data=data, method=method)
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=600) as r:
        return r.status, json.loads(r.read() or b"null")


def plan(trajectory_id, samples):
    """Submits a plan; returns (final answer, seconds from submission to final)."""
    t0 = time.monotonic()
    status, job = call(
        "POST",
        "/api/v1/plans",
        {"trajectory_id": trajectory_id, "metric": "distance", "samples": samples, "seed": 1},
    )
    while status == 202 or job.get("status") in ("queued", "running"):
        time.sleep(0.02)
        status, job = call("GET", f"/api/v1/plans/{job['id']}")
    return job, time.monotonic() - t0


def upload(name):
    _, example = call("GET", f"/api/v1/examples/{name}")
    return call("POST", "/api/v1/trajectories", example)[1]["id"]


circle, turn = upload("circle"), upload("rotate120")
long_result = {}
started = time.monotonic()
thread = threading.Thread(target=lambda: long_result.update(done=plan(circle, 100_000)))
thread.start()
time.sleep(0.5)  # the long plan is running by then (it takes seconds)
short, short_s = plan(turn, 300)
thread.join()
long_job, long_s = long_result["done"]
print(
    json.dumps(
        {
            "short_plan_s": round(short_s, 3),
            "short_status": short.get("status", "done (201)"),
            "long_plan_s": round(long_s, 3),
            "long_status": long_job.get("status", "done (201)"),
        }
    )
)
