"""Link faults of the virtual PX4 vehicles (reliability rows 16-19), from the scenario in the
configuration (`faults: [{kind, vehicle, at_s, duration_s, message}]`):

  telemetry_drop  the vehicle sends nothing, its command answers included (or only not
                  `message`, e.g. LOCAL_POSITION_NED) —
                  the offboard client must notice stale telemetry, stop streaming, ask for Hold
  inbound_drop    what the client sends never arrives (a pause of the setpoint stream) — the
                  vehicle's own offboard-loss failsafe (COM_OF_LOSS_T, then COM_OBL_RC_ACT)
  garbage         a datagram of random bytes beside every telemetry burst — parsers must count
                  and recover, never raise
  nan_position    LOCAL_POSITION_NED with NaN position and velocity, valid CRC (pymavlink passes
                  non-finite floats) — the client must reject it in the application
  forged_setpoint an attacker on the link sends the vehicle SET_ATTITUDE_TARGET with zero thrust as
                  the controller (system 245), signed with the wrong key — signing must refuse it
                  (row 20); without signing the vehicle obeys and drops

Pure: the simulator asks per vehicle and per tick; the RNG is seeded.
"""
from __future__ import annotations

import random
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from drivers.aerial_config import LINK_FAULT_KINDS as KINDS
from drivers.aerial_config import check_link_fault


@dataclass
class LinkFault:
    kind: str
    vehicle: int
    at_s: float
    duration_s: float
    message: str = ""

    def active(self, i: int, t: float) -> bool:
        return i == self.vehicle and self.at_s <= t < self.at_s + self.duration_s


class RawDatagram:
    """Bytes that pose as a message for the code that packs and sends (m.pack(mav))."""

    def __init__(self, data: bytes):
        self.data = data

    def pack(self, _mav) -> bytes:
        return self.data

    def get_type(self) -> str:
        return "GARBAGE"


class LinkFaults:
    def __init__(self, scenario: list, n_vehicles: int, seed: int = 0):
        self.faults = [LinkFault(**check_link_fault(s, f"faults[{i}]", n_vehicles)) for i, s in enumerate(scenario or [])]
        self.rng = random.Random(seed)
        self.applied = {k: 0 for k in KINDS}
        self._forger = None

    def _on(self, kind: str, i: int, t: float):
        return next((f for f in self.faults if f.kind == kind and f.active(i, t)), None)

    def injected(self, i: int, t: float) -> list:
        """Datagrams an attacker puts on vehicle i's inbound link now."""
        if not self._on("forged_setpoint", i, t):
            return []
        from drivers.mavlink_signing import link
        if self._forger is None:
            self._forger = link(245, 190, bytes(32), 10**12)        # the wrong key, a far-future timestamp
        self.applied["forged_setpoint"] += 1
        m = self._forger.set_attitude_target_encode(0, i + 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0)
        return [m.pack(self._forger)]

    def inbound(self, i: int, t: float) -> bool:
        """False if what arrives for vehicle i now is lost."""
        if self._on("inbound_drop", i, t):
            self.applied["inbound_drop"] += 1
            return False
        return True

    def replies(self, i: int, t: float, msgs: list) -> list:
        """Vehicle i's answers to what it received (COMMAND_ACK, PARAM_VALUE, ...) leave on the same
        outbound link as its telemetry: a telemetry_drop loses them too."""
        f = self._on("telemetry_drop", i, t) if self.faults else None
        if not f:
            return msgs
        kept = [m for m in msgs if f.message and m.get_type() != f.message]
        self.applied["telemetry_drop"] += len(msgs) - len(kept)
        return kept

    def outgoing(self, i: int, t: float, msgs: list) -> list:
        if not self.faults:
            return msgs
        msgs = self.replies(i, t, msgs)
        if self._on("nan_position", i, t):
            nan = float("nan")
            out = []
            for m in msgs:
                if m.get_type() == "LOCAL_POSITION_NED":
                    m = mav.MAVLink_local_position_ned_message(m.time_boot_ms, nan, nan, nan, nan, nan, nan)
                    self.applied["nan_position"] += 1
                out.append(m)
            msgs = out
        if self._on("garbage", i, t) and msgs:
            n = self.rng.randint(1, 280)
            msgs = msgs + [RawDatagram(bytes(self.rng.getrandbits(8) for _ in range(n)))]
            self.applied["garbage"] += 1
        return msgs
