"""libmotioncapture's VRPN client (PyPI motioncapture, which links the real VRPN library)
against the simulator's VrpnServer: connects to 127.0.0.1:PORT as
`motioncapture.connect("vrpn", {"hostname": ...})` does (the VRPN library's default path: the
UDP connection request, then the server's TCP callback), and prints one line per rigid body
it reports: `body NAME px py pz qw qx qy qz`, until every one of the NAMES has been seen
COUNT times or SECONDS have passed. Exit 77 when motioncapture (or numpy, which its binding
needs for positions) is not importable.

Usage: vrpn_motioncapture.py PORT SECONDS COUNT NAME...
"""

import sys
import time

try:
    import motioncapture
    import numpy  # noqa: F401  (pybind11's Eigen conversion needs it)
except ImportError as e:
    print(f"skip: {e}", flush=True)
    sys.exit(77)


def main():
    port, seconds, count = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
    names = sys.argv[4:]
    mc = motioncapture.connect("vrpn", {"hostname": f"127.0.0.1:{port}"})
    print("connected", flush=True)
    seen = {n: 0 for n in names}
    end = time.time() + seconds
    while time.time() < end:
        mc.waitForNextFrame()
        for name, body in mc.rigidBodies.items():
            p = body.position
            q = body.rotation
            values = [float(p[0]), float(p[1]), float(p[2]), q.w, q.x, q.y, q.z]
            print("body", name, " ".join(repr(float(v)) for v in values), flush=True)
            if name in seen:
                seen[name] += 1
        if all(v >= count for v in seen.values()):
            break
    print("seen", " ".join(f"{k}={v}" for k, v in seen.items()), flush=True)


main()
