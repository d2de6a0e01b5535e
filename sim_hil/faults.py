"""Fault injection on the simulator's side of the bus (../shared/reference/reliability.md, rows 1-10).

Faults come from the scenario (`faults:` in the configuration: start time, duration, kind,
message) or at run time (`inject()`, fed by the runner's control socket).  They act where a
real fault would: on the frames the simulated ECUs put on the bus, and on what the valve driver
hears.  Kinds:
  drop            the message is not sent (a dead module, a broken wire)
  freeze_counter  sent with the same alive counter every time (CRC still valid)
  jump_counter    the counter advances by 5 per frame instead of 1 (CRC still valid)
  bad_crc         the CRC byte is corrupted
  wrong_length    sent with 4 data bytes
  masquerade      an extra frame carrying the controller's own VALVE_CMD_1 id
  unknown_id      an extra frame with an id outside the DBC
  stuck           the payload freezes at its value when the fault starts (counter and CRC
                  keep running, so only a plausibility check can see it)
  implausible     the first signal's bytes (0-2) all ones: a raw value beyond the signal's range
                  (counter and CRC valid, so only the range check can catch it)
  bus_down        nothing is sent and nothing received (the simulator's interface is gone)
  deaf_driver     the valve driver hears no commands (its own timeout must zero the coils)
"""
from __future__ import annotations

from dataclasses import dataclass

from drivers.can.e2e import frame_crc

KINDS = ("drop", "freeze_counter", "jump_counter", "bad_crc", "wrong_length", "masquerade", "unknown_id", "stuck",
         "implausible", "bus_down", "deaf_driver")
NEEDS_MESSAGE = {"drop", "freeze_counter", "jump_counter", "bad_crc", "wrong_length", "stuck", "implausible"}
UNKNOWN_ID = 0x18FF7A80          # extended, not in the DBC


@dataclass
class Fault:
    kind: str
    message: str | None
    start_ns: int
    end_ns: int | None           # None: until the end of the run
    frozen: bytes | None = None
    frames: int = 0              # frames the fault has touched so far

    def active(self, t_ns: int) -> bool:
        return t_ns >= self.start_ns and (self.end_ns is None or t_ns < self.end_ns)


def validate(spec: dict, where: str = "fault") -> dict:
    from drivers.errors import ConfigError
    kind = spec.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"{where}.kind", kind, "one of " + ", ".join(KINDS))
    if kind in NEEDS_MESSAGE and not spec.get("message"):
        raise ConfigError(f"{where}.message", spec.get("message"), f"a message name (kind {kind} acts on one message)")
    for k in ("at_s", "duration_s"):
        v = spec.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0:
            raise ConfigError(f"{where}.{k}", v, "a number of seconds >= 0")
    return spec


class FaultInjector:
    def __init__(self, codec, scenario: list, own_tx_id: int):
        self.codec = codec
        self.names = {m.frame_id: m.name for m in codec.db.messages}
        self.own_tx_id = own_tx_id
        self.faults: list[Fault] = []
        self.applied = {k: 0 for k in KINDS}
        self.log: list = []             # (t_ns, text) when a fault starts
        for i, spec in enumerate(scenario):
            self._add(validate(spec, f"faults[{i}]"), 0)

    def _add(self, spec: dict, now_ns: int) -> Fault:
        start = now_ns + int(spec.get("at_s", 0.0) * 1e9)
        dur = spec.get("duration_s", 0.0)
        f = Fault(spec["kind"], spec.get("message"), start, start + int(dur * 1e9) if dur else None)
        if f.message is not None:
            self.codec.db.get_message_by_name(f.message)    # raises KeyError for an unknown name
        self.faults.append(f)
        return f

    def inject(self, spec: dict, now_ns: int) -> Fault:
        """A fault from the runtime control channel, starting now (plus at_s)."""
        return self._add(validate(spec, "inject"), now_ns)

    def _on(self, kind: str, t_ns: int, message: str | None = None):
        for f in self.faults:
            if f.kind == kind and f.active(t_ns) and (message is None or f.message == message):
                return f
        return None

    def filter_rx(self, frames: list, t_ns: int) -> list:
        """The frames the simulated ECUs hear: none with the bus down or the valve driver deaf
        (each frame a deaf driver did not hear counts as applied)."""
        if not self.faults or not frames:
            return frames
        if self._on("bus_down", t_ns):
            return []
        if self._on("deaf_driver", t_ns):
            self.applied["deaf_driver"] += len(frames)
            return []
        return frames

    def apply(self, tx: list, t_ns: int) -> list:
        if not self.faults:
            return tx
        if self._on("bus_down", t_ns):
            self.applied["bus_down"] += len(tx)
            return []
        out = []
        for fid, data in tx:
            name = self.names.get(fid)
            f = self._on("drop", t_ns, name)
            if f:
                self.applied["drop"] += 1
                continue
            raw = bytearray(data)
            touched = False
            f = self._on("stuck", t_ns, name)
            if f:
                if f.frozen is None:
                    f.frozen = bytes(raw[:6])
                raw[:6] = f.frozen
                touched = True
                self.applied["stuck"] += 1
            f = self._on("implausible", t_ns, name)
            if f:
                raw[0], raw[1], raw[2] = 0xFF, 0xFF, 0xFF
                touched = True
                self.applied["implausible"] += 1
            if self._on("freeze_counter", t_ns, name):
                raw[6] = raw[6] & 0xF0
                touched = True
                self.applied["freeze_counter"] += 1
            f = self._on("jump_counter", t_ns, name)
            if f:
                f.frames += 1
                raw[6] = (raw[6] & 0xF0) | (((raw[6] & 0x0F) + 4 * f.frames) % 15)
                touched = True
                self.applied["jump_counter"] += 1
            if touched:
                raw[7] = frame_crc(fid, bytes(raw[:7]))
            if self._on("bad_crc", t_ns, name):
                raw[7] ^= 0x5A
                self.applied["bad_crc"] += 1
            data = bytes(raw)
            if self._on("wrong_length", t_ns, name):
                data = data[:4]
                self.applied["wrong_length"] += 1
            out.append((fid, data))
        if self._on("masquerade", t_ns):
            body = bytes(7)
            out.append((self.own_tx_id, body + bytes([frame_crc(self.own_tx_id, body)])))
            self.applied["masquerade"] += 1
        if self._on("unknown_id", t_ns):
            out.append((UNKNOWN_ID, bytes(8)))
            self.applied["unknown_id"] += 1
        return out
