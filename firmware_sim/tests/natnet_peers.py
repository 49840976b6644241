"""Independent NatNet clients reading firmware-sim's NatNet server (driven by natnet_peers.rs).

    natnet_peers.py natnet SERVER_IP COMMAND_PORT DATA_PORT GROUP multicast|unicast COUNT TIMEOUT_S
    natnet_peers.py motioncapture SERVER_IP COMMAND_PORT GROUP COUNT TIMEOUT_S

Prints one line per frame decoded, fields separated by spaces, a body's by colons, floats as
Python's repr (exact for the f32 values of the wire):
- PyPI `natnet` (0.3.0): `frame N ID:TRACKED:X:Y:Z:QX:QY:QZ:QW ...` (TRACKED 0 or 1)
- PyPI `motioncapture` (1.1, libmotioncapture's optitrack backend):
  `bodies NAME:X:Y:Z:QX:QY:QZ:QW ...` (tracked bodies only; it gives no frame number)
and exits 0 after COUNT frames; exits 77 with a "skip: ..." line when the package is missing,
1 on timeout.
"""

import socket
import sys
import threading
import time

SKIP = 77


def natnet_peer(server_ip, command_port, data_port, group, transport, count, timeout_s):
    try:
        from natnet import NatNetClient
    except ImportError as e:
        print(f"skip: PyPI natnet is not importable ({e}); pip install natnet==0.3.0")
        sys.exit(SKIP)
    frames = []
    client = NatNetClient(
        server_ip_address=server_ip,
        local_ip_address="127.0.0.1",
        multicast_address=group,
        command_port=command_port,
        data_port=data_port,
        use_multicast=(transport == "multicast"),
    )
    client.on_data_frame_received_event.handlers.append(frames.append)
    client.connect(timeout=timeout_s)
    info = client.server_info
    print(f"server {info.application_name} {info.nat_net_protocol_version}", flush=True)
    client.run_async()
    deadline = time.time() + timeout_s
    printed = 0
    while printed < count and time.time() < deadline:
        while printed < len(frames) and printed < count:
            f = frames[printed]
            bodies = [":".join(map(repr, [b.id_num, int(bool(b.tracking_valid)), *b.pos, *b.rot]))
                      for b in f.rigid_bodies]
            print(" ".join(["frame", str(f.prefix.frame_number), *bodies]), flush=True)
            printed += 1
        time.sleep(0.01)
    client.stop_async()
    client.shutdown()
    sys.exit(0 if printed >= count else 1)


def motioncapture_peer(server_ip, command_port, group, count, timeout_s):
    try:
        import motioncapture
    except ImportError as e:
        print(f"skip: PyPI motioncapture is not importable ({e}); pip install motioncapture==1.1")
        sys.exit(SKIP)
    # libmotioncapture binds interface_ip:data_port and joins the group on interface_ip. Linux
    # delivers multicast only to sockets bound to the wildcard or the group, so interface_ip
    # must be 0.0.0.0, which joins on the default route's interface; the server sends on the
    # loopback interface (TTL 0, nothing leaves the machine), so this socket joins the group
    # there too, and the default IP_MULTICAST_ALL lets libmotioncapture's socket see it.
    helper = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    helper.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                      socket.inet_aton(group) + socket.inet_aton("127.0.0.1"))
    # waitForNextFrame blocks without a timeout: a watchdog ends a hung run.
    threading.Timer(timeout_s, lambda: (print("timeout", flush=True), sys.stdout.flush(),
                                        __import__("os")._exit(1))).start()
    mc = motioncapture.connect("optitrack", {
        "hostname": server_ip,
        "interface_ip": "0.0.0.0",
        "port_command": str(command_port),
    })
    for _ in range(count):
        mc.waitForNextFrame()
        bodies = []
        for name, b in mc.rigidBodies.items():
            p, q = b.position, b.rotation
            values = [float(p[0]), float(p[1]), float(p[2]), q.x, q.y, q.z, q.w]
            bodies.append(":".join([name, *map(repr, values)]))
        print(" ".join(["bodies", *bodies]), flush=True)
    helper.close()
    __import__("os")._exit(0)


def main(argv):
    kind = argv[1]
    if kind == "natnet":
        natnet_peer(argv[2], int(argv[3]), int(argv[4]), argv[5], argv[6], int(argv[7]),
                    float(argv[8]))
    elif kind == "motioncapture":
        motioncapture_peer(argv[2], int(argv[3]), argv[4], int(argv[5]), float(argv[6]))
    else:
        sys.exit(f"unknown peer {kind}")


if __name__ == "__main__":
    main(sys.argv)
