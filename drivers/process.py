"""What both processes do the same way at start-up: journal-style event lines, the
configuration with command-line overrides, and the CAN frame channels of their logs."""
from __future__ import annotations

import json
import signal
import sys
from dataclasses import dataclass
from pathlib import Path

from drivers import excavator_config, start_signals
from drivers.config import set_path
from drivers.can.bus import open_bus
from drivers.can.codec import Codec
from drivers.errors import BusInitError, ConfigError
from drivers.mcap_log import McapLogger, NullLogger, json_schema, log_budget, run_log_path

_PRIO = {"error": 3, "warning": 4, "info": 6}

# raw bus traffic, logged the same way by every node
CAN_CHANNELS = {
    "/can/rx": json_schema({"id": "integer", "data": "string", "rx_ns": "integer", "result": "string"}, "CanRxFrame"),
    "/can/tx": json_schema({"id": "integer", "data": "string", "ok": "boolean", "tx_ns": "integer"}, "CanTxFrame"),
    # datagrams from another machine on a udp_multicast bus, dropped (drivers.can.bus.ForeignAlarm);
    # frames the kernel dropped from this node's full receive queue (QueueDropAlarm)
    "/bus/alarm": json_schema({"rx_foreign_dropped": "integer", "last_source": "string",
                               "rx_queue_dropped": "integer", "receive_buffer_bytes": "integer", "text": "string"},
                              "BusAlarm"),
}


class EventLog:
    """One line per event on stderr with an sd-daemon severity prefix (<3> error, <4> warning,
    <6> info), which journald turns into priorities."""

    def __init__(self, program: str):
        self.program = program

    def __call__(self, level: str, msg: str) -> None:
        sys.stderr.write(f"<{_PRIO[level]}>{self.program}: {msg}\n")
        sys.stderr.flush()


def load_config(path: str, overrides: dict) -> dict:
    """The excavator configuration with dotted-key overrides applied, validated as a whole."""
    cfg = excavator_config.load(path)
    for key, value in overrides.items():
        cfg = excavator_config.check(set_path(cfg, key, value))
    return cfg


class DegradedLogNotice:
    """Reliability row 21: when a node's MCAP writer stops writing (disk full...), say so once,
    as an error line naming the cause, and keep the loop going.  poll() is meant for about once a
    second (every_cycles), not every cycle: asking the logger is cheap, not free."""

    def __init__(self, logger, log_event, every_cycles: int):
        self.logger, self.log_event, self.every = logger, log_event, max(1, every_cycles)
        self.said = False

    def poll(self, cycle: int) -> bool:
        """True once degraded (from the poll that noticed it on)."""
        if not self.said and cycle % self.every == 0 and self.logger.degraded:
            self.said = True
            self.log_event("error", f"MCAP log degraded, no more records are written ({self.logger.error}); "
                                    "control continues")
        return self.said


class StopFlag:
    """SIGTERM / SIGINT / SIGHUP handlers that only set flags; the loop acts at its next boundary.
    With reload=True SIGHUP asks for a reload; otherwise it stops the process like SIGTERM: its
    default action would kill it on the spot (a dropped ssh session hangs up a controller run by
    hand), with no safe stop, no finished log and the run marker left as after a crash.  Signals
    kept while the node started (drivers/start_signals.py) are acted on as if they came now."""

    def __init__(self, reload: bool = False):
        self.signal_name = None
        self.reload_requests = 0
        hup = self._on_hup if reload else self._on
        signal.signal(signal.SIGTERM, self._on)
        signal.signal(signal.SIGINT, self._on)
        signal.signal(signal.SIGHUP, hup)
        for signum in start_signals.take():      # arrived while the node was starting
            (hup if signum == signal.SIGHUP else self._on)(signum, None)

    def _on(self, signum, _frame):
        self.signal_name = signal.Signals(signum).name

    def _on_hup(self, _signum, _frame):
        self.reload_requests += 1


@dataclass
class Node:
    cfg: dict
    dbc: str
    logger: McapLogger
    codec: Codec
    bus: object


def _default_dbc(config_path: str) -> str:
    """excavator.dbc beside the configuration, else the one this checkout ships (a rig file that
    only overrides a few keys with `base:` often lives elsewhere)."""
    beside = Path(config_path).with_name("excavator.dbc")
    shipped = Path(__file__).resolve().parents[1] / "config" / "excavator.dbc"
    return str(beside if beside.exists() or not shipped.exists() else shipped)


def start_node(config_path: str, dbc_path: str | None, overrides: dict, role: str, software: dict,
               channels: dict, log_event, bus_names=()) -> Node | int:
    """Configuration, then the MCAP writer (before anything real-time), then DBC and bus.
    Returns the pieces, or the exit code after saying what was wrong (2 config, 4 bus/DBC).
    bus_names(cfg): the DBC messages this node receives or sends (kernel filters, socketcan)."""
    try:
        cfg = load_config(config_path, overrides)
    except ConfigError as exc:
        log_event("error", f"configuration refused: {exc}")
        return 2
    dbc = dbc_path or _default_dbc(config_path)
    make_logger = McapLogger if cfg["logging"].get("enabled", True) else NullLogger
    try:
        logger = make_logger(run_log_path(cfg["logging"]["directory"], role), channels,
                             {"config": {"resolved": json.dumps(cfg), "path": str(config_path)},
                              "software": dict(software, dbc=dbc)},
                             cfg["logging"]["flush_period_s"], cfg["logging"]["queue_records"],
                             *log_budget(cfg["logging"]))
    except ConfigError as exc:
        log_event("error", f"configuration refused: {exc}")
        return 2
    try:
        codec = Codec(dbc)
        names = bus_names(cfg) if callable(bus_names) else bus_names
        bus = open_bus(cfg["bus"], {codec.frame_id(n) for n in names})
    except (BusInitError, OSError, ValueError) as exc:
        log_event("error", f"bus or DBC could not be opened: {exc}")
        logger.finish({"exit": "bus init failed"})
        return 4
    return Node(cfg, dbc, logger, codec, bus)
