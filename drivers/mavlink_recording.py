"""MAVLink datagrams out of an aerial controller's MCAP file, and playback onto UDP with the
original timing — the MAVLink counterpart of drivers/can/recording.py.

/mavlink/tx holds what the controller sent to vehicle i (its setpoints and commands),
/mavlink/rx what it received from vehicle i (telemetry), both stamped with the loop's clock.
"""
from __future__ import annotations

import socket
import time

from drivers.mcap_read import read_mcap


def datagrams(path: str, directions=("tx",)) -> list:
    """[(t_s, vehicle, data bytes, direction)] in recorded order."""
    log = read_mcap(path)
    out = []
    for d in directions:
        if d not in ("rx", "tx"):
            raise ValueError(f"direction {d!r}: expected rx or tx")
        out += [(r["t_s"], r["seq"], r["vehicle"], bytes.fromhex(r["data"]), d) for _, r in log.topic(f"/mavlink/{d}")]
    out.sort(key=lambda x: x[1])
    return [(t, v, data, d) for t, _, v, data, d in out]


def play(path: str, host: str, vehicle_base_port: int, client_base_port: int, rate: float = 1.0,
         directions=("tx",), limit_s: float | None = None) -> int:
    """Send the recorded datagrams at the recorded pace divided by `rate`: the controller's (tx)
    to host:vehicle_base_port+i, the vehicles' (rx) to host:client_base_port+i.  Returns how
    many were sent."""
    if rate <= 0:
        raise ValueError(f"--rate {rate}: expected a positive speed-up factor")
    ds = datagrams(path, directions)
    if not ds:
        return 0
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0, start = ds[0][0], time.monotonic()
    sent = 0
    try:
        for t, vehicle, data, d in ds:
            rel = (t - t0) / rate
            if limit_s is not None and rel > limit_s:
                break
            wait = start + rel - time.monotonic()
            if wait > 0:
                time.sleep(wait)
            port = (vehicle_base_port if d == "tx" else client_base_port) + vehicle
            sock.sendto(data, (host, port))
            sent += 1
    finally:
        sock.close()
    return sent
