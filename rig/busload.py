"""`firmware-py busload`: the bus load of the excavator message set, from the DBC, per control
rate and bit rate, classic CAN and CAN FD side by side.

What a cycle puts on the wire comes from the DBC (which frames, how long) and from
drivers.can.busload (bit-exact frame times, stuffing included).  Stuffing depends on the data,
so the payloads are real ones: the frames both nodes send during a short lockstep run of the
rig (or a recorded log with --log), averaged per message; the worst-case bound is printed
beside.  Per-cycle messages (sensor and command frames of the message set) run at the control
rate; the feedback and heartbeat frames at their DBC cycle time, whatever the rate.
"""
from __future__ import annotations

import argparse
import copy
import json
import sys
from collections import defaultdict

from drivers import excavator_config
from drivers.can import busload as bl
from drivers.can.codec import Codec
from drivers.can.records import COMMAND_MESSAGES, SENSOR_MESSAGES, SLOW_MESSAGES
from rig.cells import DBC, ROOT, with_overrides

CLASSIC_BPS = (250_000, 500_000, 1_000_000)
FD_BPS = ((500_000, 2_000_000), (1_000_000, 5_000_000))
RATES_HZ = (100, 200, 500, 1000)


def sample_lockstep(cfg: dict, seconds: float = 3.0) -> list:
    """Frames both nodes send in the first seconds of a straight-line run (lockstep, no clock)."""
    from firmware_py.core import ControllerCore
    from sim_hil.lockstep import run_lockstep
    sent: list = []

    def tap(end):
        send = end.send

        def tapped(frame_id, data):
            sent.append((frame_id, bytes(data)))
            return send(frame_id, data)
        end.send = tapped

    def make_node(bus, codec):
        tap(bus)          # the controller's end ...
        tap(bus.peer)     # ... and the simulator's
        return ControllerCore(cfg, bus, codec)
    run_lockstep(cfg, str(DBC), make_node, max_s=seconds)
    return sent


def sample_log(paths: list) -> list:
    from drivers.mcap_read import read_mcap
    out = []
    for p in paths:
        for _, f in read_mcap(p).topic("/can/tx"):
            out.append((f["id"], bytes.fromhex(f["data"])))
    return out


def compute(frames: list, rates_hz=RATES_HZ, classic_bps=CLASSIC_BPS, fd_bps=FD_BPS) -> dict:
    codec = Codec(str(DBC))
    names = {m.frame_id: m.name for m in codec.db.messages}
    by_name = defaultdict(list)
    for fid, data in frames:
        if fid in names and len(data) == codec.length(names[fid]):
            by_name[names[fid]].append(data)

    def avg_bits(name):
        fid = codec.frame_id(name)
        samples = by_name.get(name)
        if not samples:
            raise ValueError(f"no {name} frames in the sample")
        return sum(bl.classic_frame_bits(fid, d) for d in samples) / len(samples)

    def avg_fd_s(name, nominal, data_rate):
        fid = codec.frame_id(name)
        samples = by_name.get(name)
        if not samples:
            raise ValueError(f"no {name} frames in the sample")
        return sum(bl.fd_frame_time_s(fid, d, nominal, data_rate) for d in samples) / len(samples)

    slow_hz = {n: 1000.0 / codec.db.get_message_by_name(n).cycle_time for n in SLOW_MESSAGES}
    per_cycle = {k: SENSOR_MESSAGES[k] + COMMAND_MESSAGES[k] for k in ("classic", "fd")}
    out = {"messages": {}, "classic": [], "fd": [], "sample_frames": {n: len(v) for n, v in by_name.items()},
           "skipped": {}}
    for kind in ("classic", "fd"):   # a recorded log carries one message set: the other is left out
        missing = [n for n in per_cycle[kind] + SLOW_MESSAGES if not by_name.get(n)]
        if missing:
            out["skipped"][kind] = f"no {', '.join(missing)} frames in the sample"
    if len(out["skipped"]) == 2:
        raise ValueError(f"no complete message set in the sample: {out['skipped']['classic']}")
    for n in SLOW_MESSAGES + ("classic" not in out["skipped"]) * per_cycle["classic"]:
        out["messages"][n] = {"bits_mean": avg_bits(n), "bits_worst": bl.classic_worst_bits(8)}
    slow_bits_s = sum(avg_bits(n) * hz for n, hz in slow_hz.items())
    slow_worst_s = sum(bl.classic_worst_bits(8) * hz for hz in slow_hz.values())
    cycle_bits = sum(avg_bits(n) for n in per_cycle["classic"]) if "classic" not in out["skipped"] else 0.0
    cycle_worst = bl.classic_worst_bits(8) * len(per_cycle["classic"])
    for bps in classic_bps if "classic" not in out["skipped"] else ():
        for r in rates_hz:
            load = (cycle_bits * r + slow_bits_s) / bps
            worst = (cycle_worst * r + slow_worst_s) / bps
            out["classic"].append({"rate_hz": r, "bitrate_bps": bps, "load": load, "load_worst": worst,
                                   "cycle_wire_ms": cycle_bits / bps * 1e3, "frames_per_cycle": len(per_cycle["classic"])})
    for nominal, data_rate in fd_bps if "fd" not in out["skipped"] else ():
        cyc = sum(avg_fd_s(n, nominal, data_rate) for n in per_cycle["fd"])
        cyc_worst = sum(bl.fd_worst_time_s(codec.length(n), nominal, data_rate) for n in per_cycle["fd"])
        slow = sum(avg_bits(n) * hz for n, hz in slow_hz.items()) / nominal     # classic frames on the FD bus
        slow_w = slow_worst_s / nominal
        for r in rates_hz:
            out["fd"].append({"rate_hz": r, "nominal_bps": nominal, "data_bps": data_rate, "load": cyc * r + slow,
                              "load_worst": cyc_worst * r + slow_w, "cycle_wire_ms": cyc * 1e3,
                              "frames_per_cycle": len(per_cycle["fd"])})
    return out


def _fmt(res: dict) -> str:
    lines = ["classic CAN, 9 frames per cycle (7 sensor + 2 command) + feedback and heartbeats at 10 Hz",
             f"{'rate':>6} {'bit rate':>10} {'load':>7} {'worst':>7} {'wire/cycle':>11}  fits"]
    for row in res["classic"]:
        lines.append(f"{row['rate_hz']:>4} Hz {row['bitrate_bps'] / 1e3:>7.0f} k {row['load'] * 100:>6.1f}% "
                     f"{row['load_worst'] * 100:>6.1f}% {row['cycle_wire_ms']:>8.2f} ms  "
                     f"{'yes' if row['load_worst'] < 1.0 else 'NO'}")
    lines += ["", "CAN FD (bus.fd), 2 frames of 64 bytes per cycle (SENSORS_FD, VALVE_CMD_FD) + the same slow frames",
              f"{'rate':>6} {'nominal/data':>14} {'load':>7} {'worst':>7} {'wire/cycle':>11}  fits"]
    for row in res["fd"]:
        lines.append(f"{row['rate_hz']:>4} Hz {row['nominal_bps'] / 1e3:>5.0f} k/{row['data_bps'] / 1e6:.0f} M "
                     f"{row['load'] * 100:>6.1f}% {row['load_worst'] * 100:>6.1f}% {row['cycle_wire_ms']:>8.3f} ms  "
                     f"{'yes' if row['load_worst'] < 1.0 else 'NO'}")
    for kind, why in res["skipped"].items():
        lines += ["", f"{kind}: not computed, {why}"]
    lines += ["", "load: bit-exact wire time of the sampled payloads (stuffing included); worst: every stuff "
              "bit the format allows; fits: the worst case under 100 %"]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="firmware-py busload", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "excavator.yaml"))
    ap.add_argument("--log", action="append", help="take the payloads from recorded MCAP logs instead")
    ap.add_argument("--rates", default=",".join(map(str, RATES_HZ)), help="control rates, Hz (comma-separated)")
    ap.add_argument("--bitrates", default=",".join(map(str, CLASSIC_BPS)), help="classic bit rates, bit/s")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        rates = tuple(int(x) for x in args.rates.split(","))
        bitrates = tuple(int(x) for x in args.bitrates.split(","))
        if not all(r > 0 for r in rates + bitrates):
            raise ValueError("must be positive")
    except ValueError as exc:
        print(f"error: --rates/--bitrates: comma-separated positive integers ({exc})", file=sys.stderr)
        return 2
    if args.log:
        frames = sample_log(args.log)
    else:
        cfg = excavator_config.load(args.config)
        frames = []
        for fd in (False, True):     # both message sets, from the same rig
            frames += sample_lockstep(with_overrides(copy.deepcopy(cfg), {"bus.fd": fd}))
    try:
        res = compute(frames, rates, bitrates)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        res["sample"] = {}
        codec = Codec(str(DBC))
        names = {m.frame_id: m.name for m in codec.db.messages}
        for fid, data in frames:
            if fid in names:
                res["sample"].setdefault(names[fid], []).append(data.hex())
    print(json.dumps(res) if args.json else _fmt(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
