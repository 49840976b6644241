#!/usr/bin/env python3
"""Generates tests/data/mechanics_golden.json: golden cases for the mechanics, computed by an
implementation independent of the Rust code (numpy + scipy, written from the paper, not from
docs/DESIGN.md's closed form).

- Inverse cases: the six equilibrium equations W(q) lambda = -g of paper eq. (3) are solved as a
  nonlinear system in (x2^, x3^, y3^, lambda_1..3) with scipy.optimize.least_squares, given the
  pose and the free parameters (x1^, y1^, y2^). No closed form is used.
- Direct cases: Problem 3 itself (rigid payload, non-convex) is solved with SLSQP over the six
  pose coordinates (x, y, z, roll, pitch, yaw), minimizing the height of the centre of mass
  subject to |q_i - p_i| <= l_i; tensions by numpy's pseudo-inverse. No SOCP is used.

Run: python3 tests/data/gen_golden.py > tests/data/mechanics_golden.json
(needs numpy and scipy; the JSON is committed, so tests do not need Python).
"""

import json
import numpy as np
from scipy.optimize import least_squares, minimize

G0 = 9.80665
X2P, X3P, Y3P = 1.0, 0.5, 0.87
MASS = 0.25
L = np.array([1.0, 1.0, 1.0])
P_B = np.array([[0.0, 0.0, 0.0], [X2P, 0.0, 0.0], [X3P, Y3P, 0.0]])
C_B = P_B.mean(axis=0)


def rot(roll, pitch, yaw):
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def attachments(pos, R):
    return np.array([pos + R @ (p - C_B) for p in P_B])


def wrench_balance(p, q, tensions, com):
    f = np.zeros(3)
    m = np.zeros(3)
    for i in range(3):
        u = (q[i] - p[i]) / np.linalg.norm(q[i] - p[i])
        f += tensions[i] * u
        m += tensions[i] * np.cross(p[i], u)
    g = -MASS * G0 * np.array([0, 0, 1.0])
    return np.concatenate([f + g, m + np.cross(com, g)])


def inverse_case(pos, euler, params):
    pos = np.array(pos, dtype=float)
    R = rot(*euler)
    p = attachments(pos, R)
    x1, y1, y2 = params

    def robots_of(z):
        x2, x3, y3 = z[:3]
        dirs = np.array([[x1, y1, 1.0], [x2, y2, 1.0], [x3, y3, 1.0]])
        q_b = [P_B[i] + L[i] * dirs[i] / np.linalg.norm(dirs[i]) for i in range(3)]
        return np.array([pos + R @ (qb - C_B) for qb in q_b])

    def residual(z):
        return wrench_balance(p, robots_of(z), z[3:], pos)

    sol = least_squares(residual, x0=np.array([0.3, 0.0, 0.3, 1.0, 1.0, 1.0]),
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    q = robots_of(sol.x)
    return {
        "source": "scipy least_squares on the six equilibrium equations (paper eq. 3)",
        "pose": {"position": pos.tolist(), "roll": euler[0], "pitch": euler[1], "yaw": euler[2]},
        "params": list(params),
        "expected": {
            "robots": q.tolist(),
            "attachments": p.tolist(),
            "tensions": sol.x[3:].tolist(),
            "residual_of_source": float(np.linalg.norm(residual(sol.x))),
        },
    }


def direct_case(robots, guess):
    q = np.array(robots, dtype=float)

    def pose_of(z):
        R = rot(z[3], z[4], z[5])
        return attachments(z[:3], R)

    cons = [{"type": "ineq", "fun": (lambda z, i=i: L[i] ** 2 - np.sum((q[i] - pose_of(z)[i]) ** 2))}
            for i in range(3)]
    sol = minimize(lambda z: z[2], x0=np.array(guess, dtype=float), method="SLSQP",
                   constraints=cons, options={"ftol": 1e-14, "maxiter": 500})
    p = pose_of(sol.x)
    # Tensions by the Moore-Penrose pseudo-inverse of the wrench matrix.
    W = np.zeros((6, 3))
    for i in range(3):
        u = (q[i] - p[i]) / np.linalg.norm(q[i] - p[i])
        W[:3, i] = u
        W[3:, i] = np.cross(p[i], u)
    g = -MASS * G0 * np.concatenate([[0, 0, 1.0], np.cross(sol.x[:3], [0, 0, 1.0])])
    lam = -np.linalg.pinv(W) @ g
    return {
        "source": "scipy SLSQP on Problem 3 (rigid payload, six pose coordinates); tensions by numpy pinv",
        "robots": q.tolist(),
        "expected": {
            "attachments": p.tolist(),
            "pose": {"position": sol.x[:3].tolist(), "roll": float(sol.x[3]),
                     "pitch": float(sol.x[4]), "yaw": float(sol.x[5])},
            "tensions": lam.tolist(),
            "residual_of_source": float(np.linalg.norm(W @ lam + g)),
            "rigid": True,
        },
    }


def cone_margin(p, q):
    """min eta_ij with q_i - p_i = eta_i1 (p_i - p_j) + eta_i2 (p_i - p_k) + eta_i3 e3."""
    m = np.inf
    for i, (j, k) in enumerate([(1, 2), (0, 2), (0, 1)]):
        A = np.column_stack([p[i] - p[j], p[i] - p[k], [0, 0, 1.0]])
        m = min(m, float(np.min(np.linalg.solve(A, q[i] - p[i]))))
    return m


def main():
    inverse = [
        inverse_case([0.45, 0.5, 1.0], (0.0, 0.0, 0.0), (-0.4, -0.3, -0.3)),
        inverse_case([0.45, 0.5, 1.0], (0.3, 0.0, 0.0), (-0.4, -0.3, -0.3)),
        inverse_case([0.95, 0.0, 1.0], (0.0, 0.3, 0.0), (-0.5, -0.2, -0.4)),
        inverse_case([0.2, -0.3, 1.2], (0.2, -0.25, 1.0), (-0.3, -0.4, -0.35)),
        inverse_case([-1.0, 1.0, 0.8], (-0.35, 0.1, -2.5), (-0.6, -0.5, -0.2)),
        inverse_case([-1.0, 1.0, 0.8], (-0.35, 0.1, -2.5), (-0.4, -0.6, -0.6)),
        inverse_case([1.5, -1.2, 1.4], (0.1, 0.35, 2.2), (-0.5, -0.3, -0.5)),
    ]
    direct = []
    outside_cone = []
    for case in inverse:
        pose = case["pose"]
        guess = pose["position"] + [pose["roll"], pose["pitch"], pose["yaw"]]
        # Start the second solver away from the answer so it has to find it.
        guess = [guess[0] + 0.05, guess[1] - 0.05, guess[2] - 0.1, guess[3] + 0.05,
                 guess[4] - 0.05, guess[5] + 0.05]
        d = direct_case(case["expected"]["robots"], guess)
        margin = cone_margin(np.array(d["expected"]["attachments"]), np.array(d["robots"]))
        d["expected"]["cone_margin"] = margin
        if margin > 0:
            direct.append(d)
        else:
            # A rigid equilibrium exists (the second solver found it), but Proposition 1 does not
            # hold: the relaxed SOCP is free to answer with a lower, shrunken triangle.
            d["source"] += "; outside the cone constraints"
            d["expected"]["socp_rigid"] = False
            outside_cone.append(d)
    out = {
        "about": "Golden cases for skyhook's mechanics with the paper's payload "
                 "(x2p = 1, x3p = 0.5, y3p = 0.87 m, 0.25 kg, centroid, 1 m cables, g0 = 9.80665). "
                 "Generated by tests/data/gen_golden.py, an implementation independent of the "
                 "Rust code. Units: m, rad, N.",
        "inverse": inverse,
        "direct": direct,
        "outside_cone": outside_cone,
        "non_rigid": [{
            "source": "hand-made: all three robots at one point above the centroid; every "
                      "robot is outside its cone, and the relaxed SOCP collapses the triangle "
                      "(all attachment points can hang 1 m below the robots)",
            "robots": [[0.5, 0.29, 2.0], [0.5, 0.29, 2.0], [0.5, 0.29, 2.0]],
            "expected": {"rigid": False, "unique": False, "min_rigidity_error": 0.5},
        }],
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
