"""Replay of an aerial controller log: the collaborative loop re-run on the datagrams it received.

The service records every datagram it received (`/mavlink/rx`, with the loop clock at which it
was drained), every cycle's clock (`/aerial/cycle`) and every datagram it sent (`/mavlink/tx`),
all under one sequence number.  Replay rebuilds AerialApp from the recorded configuration, law
and DCC switch, feeds the received datagrams through a fresh MAVLink parser and runs `cycle(t)`
at the recorded clock, in the recorded order, and compares what it would send with what was
sent: the same bytes when nothing changed; with --set, the first differing message field.
"""
from __future__ import annotations

import json
import math

from pymavlink.dialects.v20 import common as mav

from drivers import aerial_config
from drivers.config import set_path
from drivers.mavlink_link import pack_next
from firmware_py.aerial.app import AerialApp


def _fields(msg) -> dict:
    """A message's numeric fields, arrays flattened, for a field-by-field comparison."""
    out = {}
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                out[f"{name}[{i}]"] = float(x)
        elif isinstance(v, (int, float)):
            out[name] = float(v)
    return out


def _unpack(data: bytes):
    """One datagram's first message, decoded by a parser of its own (no sequence state)."""
    p = mav.MAVLink(None)
    p.robust_parsing = True
    return (p.parse_buffer(data) or [None])[0]


def is_aerial_log(log) -> bool:
    return any(t in log.topics for t in ("/aerial/cycle", "/aerial/tracking"))


def upgrade_recorded(cfg: dict) -> dict:
    """A configuration recorded before keys were added since, with those keys at the values that
    change nothing the recording did (the log in one file, signing from the hex key)."""
    cfg["link"].setdefault("signing_key_file", "")
    cfg["link"].setdefault("allow_unsigned_beyond_loopback", False)
    cfg["link"].setdefault("receive_buffer_bytes", 212992)  # 2026-12-17; the kernel's default it ran with
    cfg["controller"].setdefault("max_overruns_in_row", 10)  # 2026-12-17; its cycles record no overrun
    for key in ("max_file_mb", "keep_total_mb"):            # 2026-12-16
        cfg["logging"].setdefault(key, 0.0)
    return cfg


def replay_aerial(log, path: str, overrides: dict | None = None) -> dict:
    meta = log.metadata.get("config", {})
    if "resolved" not in meta:
        raise ValueError(f"{path}: no recorded configuration (metadata 'config')")
    cfg = upgrade_recorded(json.loads(meta["resolved"]) if isinstance(meta["resolved"], str) else meta["resolved"])
    overrides = dict(overrides or {})
    hex_key, file_key = "link.signing_key_hex", "link.signing_key_file"
    for given, other in ((hex_key, file_key), (file_key, hex_key)):
        if given in overrides and other not in overrides:
            overrides[other] = ""                            # the key given replaces the recorded one
    for k, v in overrides.items():
        cfg = set_path(cfg, k, v)
    if cfg["link"].get("signing_key_hex") == "<redacted>":
        raise ValueError(f"{path} was recorded with MAVLink signing; the log keeps no key: give it with "
                         f"--set link.signing_key_hex=<64 hex digits> or --set link.signing_key_file=<path>")
    cfg = aerial_config.load_dict(cfg)
    sw = log.metadata.get("software", {})
    law = sw.get("law", "ntsm")
    dcc = str(sw.get("dcc", "True")).lower() in ("true", "1")
    cycles = [r for _, r in log.topic("/aerial/cycle")]
    if not cycles:
        raise ValueError(f"{path}: no /aerial/cycle records; recorded before aerial replay existed?")
    timeline = sorted([("rx", r) for _, r in log.topic("/mavlink/rx")] + [("cycle", r) for r in cycles]
                      + [("tx", r) for _, r in log.topic("/mavlink/tx")], key=lambda e: e[1]["seq"])
    seqs = [e[1]["seq"] for e in timeline]
    gaps = (seqs[-1] + 1 - seqs[0]) - len(set(seqs))       # records the writer dropped
    not_replayed = 0
    if log.missing_parts:
        # log parts deleted by the budget: what the controller heard then is gone, so the replay
        # ends where the first of them began (the first jump in the sequence)
        cut = next((i for i in range(1, len(seqs)) if seqs[i] > seqs[i - 1] + 1), len(seqs))
        not_replayed = sum(1 for kind, _ in timeline[cut:] if kind == "cycle")
        timeline = timeline[:cut]
    sent_after = {}                                       # a cycle's datagrams follow its seq
    cur = None
    for kind, r in timeline:
        if kind == "cycle":
            cur = r["seq"]
            sent_after[cur] = []
        elif kind == "tx" and cur is not None:
            sent_after[cur].append((r["vehicle"], bytes.fromhex(r["data"])))
    app = AerialApp(cfg, law, dcc, signing_timestamp=int(sw.get("signing_initial_timestamp", 0)),
                    after_gap=sw.get("estimates_after_a_missed_cycle", "none"),   # as it ran
                    loss_timeout_from_vehicle=sw.get("offboard_loss_timeout") == "from_vehicle")
    # recordings made before 2026-12-16 sent every frame as number 0 (drivers/mavlink_link.py)
    pack = pack_next if sw.get("mavlink_seq") == "counted" else (lambda m, mav: m.pack(mav))
    mismatched, max_diff, first, compared = 0, 0.0, None, 0
    for kind, r in timeline:
        if kind == "rx":
            for m in app.decode(r["vehicle"], bytes.fromhex(r["data"])):
                app.receive(r["vehicle"], m, r["t_s"])
            continue
        if kind != "cycle":
            continue
        out = app.cycle(r["t_s"], r.get("overrun", False))     # recorded since 2026-12-17
        replayed = [(i, pack(m, app.clients[i].mav)) for i, msgs in enumerate(out) for m in msgs]
        recorded = sent_after[r["seq"]]
        compared += 1
        bad = False
        if len(recorded) != len(replayed):
            bad = True
            if first is None:
                first = {"cycle": r["cycle"], "signal": "message count", "recorded": len(recorded), "replayed": len(replayed)}
        for (vi, a), (vj, b) in zip(recorded, replayed):
            if a == b and vi == vj:
                continue
            bad = True
            ma, mb = _unpack(a), _unpack(b)
            if ma is None or mb is None or ma.get_type() != mb.get_type() or vi != vj:
                if first is None:
                    first = {"cycle": r["cycle"], "signal": f"vehicle {vi + 1} message",
                             "recorded": ma.get_type() if ma else None, "replayed": mb.get_type() if mb else None}
                continue
            fa, fb = _fields(ma), _fields(mb)
            for name in fa:
                d = abs(fa[name] - fb.get(name, math.nan))
                if d > 0.0 or math.isnan(d):
                    if not math.isnan(d):
                        max_diff = max(max_diff, d)
                    if first is None:
                        first = {"cycle": r["cycle"], "signal": f"vehicle {vi + 1} {ma.get_type()}.{name}",
                                 "recorded": fa[name], "replayed": fb.get(name)}
        mismatched += bad
    return {"log": path, "kind": "aerial", "law": law, "dcc": dcc, "cycles": compared,
            "mismatched_cycles": mismatched, "max_abs_output_diff": max_diff, "first_mismatch": first,
            "overrides": {k: ("<redacted>" if k == "link.signing_key_hex" else v) for k, v in (overrides or {}).items()},
            "recording_complete": log.complete and gaps == 0,
            "records": len(timeline), "missing_records": gaps,
            "cycles_after_a_gap_not_replayed": not_replayed, "missing_parts": log.missing_parts}
