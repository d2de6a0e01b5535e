"""Raw CAN frames out of a run's MCAP file: export to the formats other tools read (candump's
`-L` log via python-can's CanutilsLogWriter, Vector BLF via BLFWriter) and playback onto a bus
with the original timing, like can-utils' canplayer.

Both directions a process saw are in its log: /can/rx (with the receive time) and /can/tx
(stamped when written to the log).  The frames are merged in time order.
"""
from __future__ import annotations

import time

import can

from drivers.mcap_read import read_mcap


def frames(path: str, directions=("rx", "tx")) -> list:
    """[(t_ns, id, data bytes, direction)] in time order."""
    log = read_mcap(path)
    out = []
    if "rx" in directions:
        out += [(r.get("rx_ns", t), r["id"], bytes.fromhex(r["data"]), "rx") for t, r in log.topic("/can/rx")]
    if "tx" in directions:
        out += [(t, r["id"], bytes.fromhex(r["data"]), "tx") for t, r in log.topic("/can/tx")]
    out.sort(key=lambda f: f[0])
    return out


def export(path: str, out_path: str, fmt: str, channel: str = "vcan0", directions=("rx", "tx")) -> int:
    """Write the frames as candump `-L` text or BLF; returns the number of frames written."""
    fs = frames(path, directions)
    if not fs:
        raise ValueError(f"{path}: no /can/rx or /can/tx records")
    t0 = fs[0][0]
    if fmt == "candump":
        writer = can.CanutilsLogWriter(out_path, channel=channel)
    elif fmt == "blf":
        writer = can.BLFWriter(out_path, channel=1)
    else:
        raise ValueError(f"format {fmt!r}: expected candump or blf")
    base = time.time() - (fs[-1][0] - t0) / 1e9           # absolute stamps: the run ended "now"
    with writer:
        for t_ns, fid, data, direction in fs:
            writer.on_message_received(can.Message(timestamp=base + (t_ns - t0) / 1e9, arbitration_id=fid,
                                                   is_extended_id=fid > 0x7FF, data=data, channel=channel,
                                                   is_rx=direction == "rx", dlc=len(data)))
    return len(fs)


def play(path: str, bus, rate: float = 1.0, directions=("tx",), limit_s: float | None = None) -> int:
    """Send the recorded frames onto `bus` (anything with send(id, data)) at the recorded pace
    divided by `rate`; returns the number of frames sent."""
    if rate <= 0:
        raise ValueError(f"--rate {rate}: expected a positive speed-up factor")
    fs = frames(path, directions)
    if not fs:
        return 0
    t0, start = fs[0][0], time.monotonic_ns()
    sent = 0
    for t_ns, fid, data, _ in fs:
        rel = (t_ns - t0) / rate
        if limit_s is not None and rel > limit_s * 1e9:
            break
        wait = start + rel - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait / 1e9)
        bus.send(fid, data)
        sent += 1
    return sent
