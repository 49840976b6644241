"""A stock ground station for tests/gcs_forward.rs: pymavlink acting as QGroundControl
(system 255, component 190) on a UDP port of its own, attached to the station through
`[gcs] forward`.

It prints `port N` first (the port it listens on), then, as one JSON line, what it saw: the
systems it heard heartbeats from, a parameter read of vehicle 2 answered, and the outcomes
(COMMAND_ACK result, STATUSTEXT) of a disarm of vehicle 1 and a LAND mode change of vehicle 3
sent while the vehicles fly OFFBOARD, as QGroundControl's "Disarm" and "Land" would.
"""

import json
import sys
import time

from pymavlink import mavutil

OFFBOARD = 6  # PX4 main mode (px4_custom_mode.h)
AUTO, AUTO_LAND = 4, 6  # PX4 main mode AUTO, sub mode LAND


def main():
    timeout_s = float(sys.argv[1]) if len(sys.argv) > 1 else 120.0
    conn = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=255, source_component=190, dialect="common"
    )
    print("port", conn.port.getsockname()[1], flush=True)
    m = conn.mav
    heard, systems = set(), set()
    param = None
    acks, texts = {}, []
    sent = {}
    next_hb = 0.0
    deadline = time.time() + timeout_s
    offboard = set()
    while time.time() < deadline:
        now = time.time()
        if now >= next_hb:
            next_hb = now + 1.0
            m.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        msg = conn.recv_match(blocking=True, timeout=0.05)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        src = msg.get_srcSystem()
        if not systems:
            # udpin answers the address it last heard from: the first heartbeat that can go out.
            next_hb = 0.0
        systems.add(src)
        t = msg.get_type()
        if t == "HEARTBEAT":
            heard.add(src)
            armed = msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            if armed and (msg.custom_mode >> 16) & 0xFF == OFFBOARD:
                offboard.add(src)
        elif t == "PARAM_VALUE" and src == 2 and msg.param_id == "MPC_THR_HOVER":
            param = param or {"system": src, "name": msg.param_id, "value": msg.param_value}
        elif t == "COMMAND_ACK" and msg.target_system == 255:
            acks.setdefault(f"{src}:{msg.command}", msg.result)
        elif t == "STATUSTEXT" and "skyhook" in msg.text:
            texts.append({"system": src, "text": msg.text})
        # Asked again every 2 s until answered, as QGroundControl retries.
        if heard >= {1, 2, 3} and param is None and now - sent.get("param", 0.0) > 2.0:
            sent["param"] = now
            m.param_request_read_send(2, 1, b"MPC_THR_HOVER", -1)
        if {1, 3} <= offboard and "disarm" not in sent:
            sent["disarm"] = now
            m.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0)
            m.command_long_send(
                3, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
                mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO, AUTO_LAND, 0, 0, 0, 0,
            )
        if param and len(acks) >= 2 and len(texts) >= 2:
            break
    print(json.dumps({
        "heard": sorted(heard), "systems": sorted(systems), "param": param,
        "acks": acks, "texts": texts,
    }), flush=True)


if __name__ == "__main__":
    main()
