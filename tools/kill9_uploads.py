#!/usr/bin/env python3
"""kill -9 of `skyhook serve` during uploads: no acknowledged write is lost (docs/RELIABILITY.md).

Each round starts `skyhook serve` on one data directory, uploads trajectories from a few client
threads (and submits plan jobs), and kills the server with SIGKILL at a random moment. After the
last round a fresh server must answer every trajectory it acknowledged (201) and every plan job
it accepted (202), each job `done` or `failed` with the reason `interrupted`, never lost or still
`queued`/`running`.

    python3 tools/kill9_uploads.py --rounds 40 [--seed 1] [--binary target/release/skyhook]

Prints one line per round and a JSON summary; exits 1 when an acknowledged write is missing.
"""

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.request

TOKEN = "kill9-token-0123456789abcdef"


def request(base, method, path, body=None, timeout=5.0):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method)
    req.add_header("Authorization", f"Bearer {TOKEN}")
    if data is not None:
        req.add_header("Content-Type", "application/json")
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read() or b"null")
    except urllib.error.HTTPError as e:
        return e.code, None
    except (urllib.error.URLError, ConnectionError, TimeoutError, OSError):
        return None, None


def start(binary, config, data_dir, port):
    env = dict(os.environ, SKYHOOK_TOKEN=TOKEN)
    proc = subprocess.Popen(
        [binary, "serve", "--config", config, "--bind", f"127.0.0.1:{port}", "--data-dir", data_dir],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    for _ in range(200):
        status, _ = request(base, "GET", "/api/v1/health", timeout=1.0)
        if status == 200:
            return proc, base
        time.sleep(0.05)
    proc.kill()
    raise SystemExit("the server did not come up")


def uploader(base, trajectory, stop, acked_trajectories, acked_jobs, lock, plan_every):
    n = 0
    while not stop.is_set():
        body = dict(trajectory, name=f"k9-{threading.get_ident()}-{n}")
        status, answer = request(base, "POST", "/api/v1/trajectories", body)
        if status == 201:
            with lock:
                acked_trajectories.add(answer["id"])
            if n % plan_every == 0:
                plan = {"trajectory_id": answer["id"], "metric": "distance", "samples": 300}
                status, job = request(base, "POST", "/api/v1/plans", plan)
                if status == 202:
                    with lock:
                        acked_jobs.add(job["id"])
        elif status is None:
            return  # the server is gone
        n += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clients", type=int, default=4)
    ap.add_argument("--binary", default="target/release/skyhook")
    ap.add_argument("--config", default="config/default.toml")
    ap.add_argument("--port", type=int, default=18181)
    args = ap.parse_args()
    rng = random.Random(args.seed)
    data_dir = tempfile.mkdtemp(prefix="skyhook-kill9-")
    acked_trajectories, acked_jobs, lock = set(), set(), threading.Lock()
    trajectory = None
    for k in range(args.rounds):
        proc, base = start(args.binary, args.config, data_dir, args.port)
        if trajectory is None:
            _, trajectory = request(base, "GET", "/api/v1/examples/line")
        stop = threading.Event()
        threads = [
            threading.Thread(
                target=uploader,
                args=(base, trajectory, stop, acked_trajectories, acked_jobs, lock, 25),
                daemon=True,
            )
            for _ in range(args.clients)
        ]
        for t in threads:
            t.start()
        time.sleep(rng.uniform(0.3, 1.5))
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        stop.set()
        for t in threads:
            t.join(timeout=10)
        print(f"round {k + 1}: {len(acked_trajectories)} trajectories, {len(acked_jobs)} jobs acknowledged so far", flush=True)
    proc, base = start(args.binary, args.config, data_dir, args.port)
    try:
        missing = [i for i in sorted(acked_trajectories) if request(base, "GET", f"/api/v1/trajectories/{i}")[0] != 200]
        lost_jobs, job_states = [], {}
        for i in sorted(acked_jobs):
            status, job = request(base, "GET", f"/api/v1/plans/{i}")
            if status != 200:
                lost_jobs.append(i)
                continue
            state = job["status"]
            if state == "failed":
                state += "/" + ((job.get("error") or {}).get("code") or "?")
            job_states[state] = job_states.get(state, 0) + 1
    finally:
        proc.kill()
        proc.wait()
    unfinished = sum(n for s, n in job_states.items() if s in ("queued", "running"))
    summary = {
        "rounds": args.rounds,
        "seed": args.seed,
        "acknowledged_trajectories": len(acked_trajectories),
        "missing_trajectories": len(missing),
        "acknowledged_jobs": len(acked_jobs),
        "missing_jobs": len(lost_jobs),
        "jobs_after_restart": job_states,
        "data_dir": data_dir,
    }
    print(json.dumps(summary, indent=2))
    sys.exit(1 if missing or lost_jobs or unfinished else 0)


if __name__ == "__main__":
    main()
