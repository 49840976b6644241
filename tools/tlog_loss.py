#!/usr/bin/env python3
"""Downlink loss per vehicle in a QGroundControl tlog, from MAVLink sequence-number gaps.

Usage: tlog_loss.py FILE.tlog   Records: 8-byte timestamp (us, big-endian), then one frame.
"""
import sys
from collections import defaultdict

data = open(sys.argv[1], "rb").read()
i, last, got, lost = 0, {}, defaultdict(int), defaultdict(int)
while i + 8 < len(data):
    j = i + 8
    magic = data[j]
    if magic == 0xFD:
        n = 12 + data[j + 1] + (13 if data[j + 2] & 1 else 0)
        seq, sysid, compid = data[j + 4], data[j + 5], data[j + 6]
    elif magic == 0xFE:
        n = 8 + data[j + 1]
        seq, sysid, compid = data[j + 2], data[j + 3], data[j + 4]
    else:
        sys.exit(f"no frame at offset {j}")
    i = j + n
    if not 1 <= sysid <= 3:
        continue  # the station's own frames and motion capture
    key = (sysid, compid)
    if key in last:
        lost[key] += (seq - last[key] - 1) % 256
    got[key] += 1
    last[key] = seq
for key in sorted(got):
    print(f"system {key[0]} component {key[1]}: {got[key]} frames, {lost[key]} missing, "
          f"{100 * lost[key] / (got[key] + lost[key]):.1f}% lost")
