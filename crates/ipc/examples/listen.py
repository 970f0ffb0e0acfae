#!/usr/bin/env python3
"""Prints radar-slam poses received over iceoryx2 (PyPI package `iceoryx2`, 0.10).

Usage: .venv/bin/python crates/ipc/examples/listen.py SERVICE [COUNT] [--json]

The ctypes struct mirrors `radar_ipc::PoseMessage` (crates/ipc/src/message.rs) byte for byte;
its type name carries the layout version, so a mismatched program is refused when it opens
the service instead of misreading memory. Exits after COUNT poses, or when the publisher has
gone and nothing arrived for 2 s.
"""

import ctypes
import json
import sys
import time

import iceoryx2 as iox2


class PoseMessage(ctypes.Structure):
    """`radar_ipc::PoseMessage` v1: 160 bytes, native endianness."""

    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("radar_timestamp", ctypes.c_int64),  # first-row timestamp, UNIX us
        ("timestamp", ctypes.c_int64),  # scan mid-time, UNIX us
        ("x", ctypes.c_double),  # metres
        ("y", ctypes.c_double),  # metres
        ("yaw", ctypes.c_double),  # radians, positive turns x towards y
        ("covariance", ctypes.c_double * 9),  # row-major (x, y, yaw)
        ("kind", ctypes.c_uint32),  # 0 odometry, 1 optimised, 2 localised (prior map)
        ("flags", ctypes.c_uint32),  # bit 0: covariance known
        ("frame_id", ctypes.c_uint8 * 32),  # UTF-8, NUL padded
    ]

    @staticmethod
    def type_name() -> str:
        return "radar_slam::PoseMessage/v1"


assert ctypes.sizeof(PoseMessage) == 160


def as_dict(m: PoseMessage) -> dict:
    frame = bytes(m.frame_id).split(b"\0", 1)[0].decode("utf-8", "replace")
    return {
        "sequence": m.sequence,
        "kind": ["odometry", "optimised", "localised"][m.kind] if m.kind < 3 else m.kind,
        "frame_id": frame,
        "radar_timestamp": m.radar_timestamp,
        "timestamp": m.timestamp,
        "x": m.x,
        "y": m.y,
        "yaw": m.yaw,
        "covariance": list(m.covariance) if m.flags & 1 else None,
        "localised": bool(m.flags & 2) if m.kind == 2 else None,
    }


def main(argv):
    as_json = "--json" in argv
    args = [a for a in argv if a != "--json"]
    service_name = args[0] if args else "radar_slam/poses"
    count = int(args[1]) if len(args) > 1 else None

    # Quiet while iceoryx2 looks for its (optional) config file, then warnings only.
    iox2.set_log_level(iox2.LogLevel.Error)
    node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)
    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    while True:
        try:
            service = (
                node.service_builder(iox2.ServiceName.new(service_name))
                .publish_subscribe(PoseMessage)
                .open()
            )
            break
        except iox2.PublishSubscribeOpenError:
            time.sleep(0.02)  # the publisher has not created it yet
    subscriber = service.subscriber_builder().create()

    received, last = 0, time.monotonic()
    while count is None or received < count:
        sample = subscriber.receive()
        if sample is None:
            gone = service.dynamic_config.number_of_publishers == 0
            if gone and time.monotonic() - last > 2.0:
                break
            time.sleep(0.0005)
            continue
        pose = as_dict(sample.payload().contents)
        sample.delete()
        if as_json:
            print(json.dumps(pose), flush=True)
        else:
            print(
                f"{pose['sequence']} {pose['kind']} {pose['frame_id']} "
                f"{pose['radar_timestamp']} x={pose['x']:.3f} y={pose['y']:.3f} yaw={pose['yaw']:.5f}",
                flush=True,
            )
        received, last = received + 1, time.monotonic()


if __name__ == "__main__":
    main(sys.argv[1:])
