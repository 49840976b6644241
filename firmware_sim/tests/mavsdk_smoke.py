#!/usr/bin/env python3
"""MAVSDK against a standalone `firmware-sim --scenario hover`.

Uses the native Python binding (`pip install mavsdk`, version 4 or later, which ships the
MAVSDK C++ library in its wheel) as a ground station on one vehicle's link, and waits for the
first attitude, position_velocity_ned and flight mode it reports. Prints one JSON object per
value and exits 0 when all three arrive and make sense (a vehicle hovering in HOLD), 1 when one
does not, and 77 when mavsdk is not installed (the caller reports the skip).

    python3 firmware_sim/tests/mavsdk_smoke.py --url udpin://0.0.0.0:14540
"""

import argparse
import asyncio
import json
import math
import sys

SKIP = 77

try:
    import mavsdk
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync
except ImportError as error:  # mavsdk missing, or the gRPC wrapper (mavsdk < 4)
    print(f"SKIP: the native mavsdk binding (>= 4) is not importable: {error}", flush=True)
    sys.exit(SKIP)


async def first(stream, timeout_s):
    """The first value of an async subscription, within `timeout_s`."""
    return await asyncio.wait_for(stream.__anext__(), timeout_s)


async def run(url, timeout_s):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(url)
        system = await m.first_autopilot(timeout_s=timeout_s)
        if system is None:
            print(json.dumps({"error": f"no autopilot on {url} within {timeout_s} s"}))
            return 1
        telemetry = TelemetryAsync(system)
        att = await first(telemetry.subscribe_attitude_euler(), timeout_s)
        print(json.dumps({"attitude_deg": [att.roll_deg, att.pitch_deg, att.yaw_deg]}), flush=True)
        pv = await first(telemetry.subscribe_position_velocity_ned(), timeout_s)
        p, v = pv.position, pv.velocity
        print(
            json.dumps(
                {
                    "position_ned_m": [p.north_m, p.east_m, p.down_m],
                    "velocity_ned_m_s": [v.north_m_s, v.east_m_s, v.down_m_s],
                }
            ),
            flush=True,
        )
        mode = await first(telemetry.subscribe_flight_mode(), timeout_s)
        print(json.dumps({"flight_mode": mode.name, "mavsdk": mavsdk.__version__}), flush=True)
        checks = {
            "attitude is level": abs(att.roll_deg) < 10 and abs(att.pitch_deg) < 10,
            "the vehicle hovers above the floor": -3.0 < p.down_m < -1.0,
            "it is at rest": math.sqrt(v.north_m_s**2 + v.east_m_s**2 + v.down_m_s**2) < 0.2,
            "the flight mode is HOLD": mode == FlightMode.HOLD,
        }
        failed = [name for name, ok in checks.items() if not ok]
        if failed:
            print(json.dumps({"failed": failed}), flush=True)
            return 1
        return 0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="udpin://0.0.0.0:14540", help="MAVSDK connection URL")
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds per value")
    args = parser.parse_args()
    try:
        return asyncio.run(run(args.url, args.timeout))
    except asyncio.TimeoutError:
        print(json.dumps({"error": f"a value did not arrive within {args.timeout} s"}), flush=True)
        return 1


if __name__ == "__main__":
    sys.exit(main())
