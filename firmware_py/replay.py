"""`firmware-py replay logs/<run>_firmware_*.mcap`: re-run the controller offline on exactly the
inputs it consumed and compare its outputs with the commands it sent, cycle by cycle.

The controller is rebuilt from the configuration recorded in the file (metadata `config`),
optionally changed with --set (to see what a tuning change would have done on a real
recording); reloads recorded in /ctrl/config are applied at the cycle they happened.  The
controller's outputs are a function of its configuration and its input sequence alone, so an
unchanged replay must match bit for bit.  Events from outside the loop that the log records —
configuration reloads and stop requests — are applied at the cycle they happened.
"""
from __future__ import annotations

import json
import math
import sys

from drivers import excavator_config
from drivers.config import set_path
from drivers.errors import ConfigError
from drivers.mcap_read import read_mcap
from firmware_py.excavator import F_RESTART, ExcavatorController, Inputs

SIGNALS = ("boom_up_ma", "boom_down_ma", "arm_in_ma", "arm_out_ma", "bucket_curl_ma", "bucket_dump_ma")


def _floats(values) -> list:
    return [math.nan if v is None else float(v) for v in values]


def replay(path: str, overrides: dict | None = None) -> dict:
    log = read_mcap(path)
    from firmware_py.aerial.replay import is_aerial_log, replay_aerial
    if is_aerial_log(log):
        return replay_aerial(log, path, overrides)
    meta = log.metadata.get("config")
    if not meta or "resolved" not in meta:
        raise ValueError(f"{path}: no recorded configuration (metadata 'config'); is this a controller log?")
    cfg = json.loads(meta["resolved"]) if isinstance(meta["resolved"], str) else meta["resolved"]
    filled = []
    try:
        cfg = excavator_config.check(cfg)
    except ConfigError:
        # a recording older than keys added since: take those from the shipped configuration
        from pathlib import Path

        from drivers.config import _merge, read_yaml
        current = read_yaml(Path(__file__).resolve().parents[1] / "config" / "excavator.yaml")
        filled = sorted(k for k in current if k not in cfg)
        cfg = excavator_config.check(_merge(current, cfg))
    for k, v in (overrides or {}).items():
        cfg = excavator_config.check(set_path(cfg, k, v))
    app = ExcavatorController(cfg)
    inputs = sorted((r for _, r in log.topic("/ctrl/inputs")), key=lambda r: r["cycle"])
    commands = {r["cycle"]: r for _, r in log.topic("/ctrl/command")}
    reloads = {r["cycle"]: r for _, r in log.topic("/ctrl/config") if r["event"] == "reloaded"}
    # a stop request (SIGTERM) is an input from outside the loop too: apply it where it came
    stops = {r["cycle"]: r["reason"] for _, r in log.topic("/ctrl/state") if r["name"] == "STOPPING"}
    # so is the latch after an unclean restart (the service's run marker, not the loop, decides it)
    latches = {r["cycle"]: r["reason"] for _, r in log.topic("/ctrl/state")
               if r["name"] == "FAULT" and r["fault_bits"] & F_RESTART}
    if not inputs:
        raise ValueError(f"{path}: no /ctrl/inputs records to replay")
    # a gap (log parts deleted by the budget, records the writer dropped): the controller's state
    # after it is unknown, so the replay ends at the last cycle before it
    gap = next((i for i in range(1, len(inputs)) if inputs[i]["cycle"] != inputs[i - 1]["cycle"] + 1), None)
    not_replayed = 0
    if gap is not None:
        not_replayed, inputs = len(inputs) - gap, inputs[:gap]
    mismatched, max_diff, first = 0, 0.0, None
    for rec in inputs:
        if app.k in reloads and not overrides:
            app.reconfigure(excavator_config.check({**cfg, "controller": reloads[app.k]["controller"]})["controller"])
        if app.k in stops:
            app.stop(stops[app.k])
        if app.k in latches:
            app.fault(F_RESTART, latches[app.k])
        inp = Inputs(_floats(rec["angle_rad"]), _floats(rec["rate_rad_s"]), _floats(rec["pressure_pa"]),
                     dict(rec["missed_cycles"]), rec["masquerade"], rec["overrun"], rec.get("sample_index"),
                     rec.get("valve_fb"))       # None in recordings older than the driver checks
        out = app.step(inp)
        cmd = commands.get(rec["cycle"])
        if cmd is None:
            continue
        bad = False
        for name, a, b in zip(SIGNALS, cmd["currents_ma"], out.currents_ma):
            d = abs(a - b)
            max_diff = max(max_diff, d)
            if d > 0.0:
                bad = True
                if first is None:
                    first = {"cycle": rec["cycle"], "signal": name, "recorded": a, "replayed": b}
        if cmd["state"] != out.state:
            bad = True
            if first is None:
                first = {"cycle": rec["cycle"], "signal": "state", "recorded": cmd["state"], "replayed": out.state}
        mismatched += bad
    return {"log": path, "cycles": len(inputs), "mismatched_cycles": mismatched, "max_abs_output_diff": max_diff,
            "first_mismatch": first, "overrides": overrides or {}, "recording_complete": log.complete,
            "keys_from_current_config": filled, "cycles_after_a_gap_not_replayed": not_replayed,
            "missing_parts": log.missing_parts}


def main(path: str, overrides: dict, as_json: bool) -> int:
    try:
        r = replay(path, overrides)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if as_json:
        print(json.dumps(r))
    else:
        unit = "(setpoint field units)" if r.get("kind") == "aerial" else "mA"
        print(f"{r['cycles']} cycles replayed from {path}: {r['mismatched_cycles']} differ, "
              f"max |output difference| {r['max_abs_output_diff']:.6g} {unit}")
        if r.get("cycles_after_a_gap_not_replayed"):
            print(f"{r['cycles_after_a_gap_not_replayed']} recorded cycles after a gap in the recording not replayed"
                  + (f" (log parts missing: {', '.join(r['missing_parts'])})" if r.get("missing_parts") else ""))
        if r["first_mismatch"]:
            m = r["first_mismatch"]
            print(f"first difference at cycle {m['cycle']}: {m['signal']} recorded {m['recorded']} replayed {m['replayed']}")
    return 0 if r["mismatched_cycles"] == 0 or overrides else 1
