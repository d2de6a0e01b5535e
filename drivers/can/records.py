"""Typed records for every DBC message, SI units in the field names.

DBC signal names carry their wire unit (angle_deg, boom_head_bar, boom_up_ma); the codec
converts by suffix: _deg -> _rad, _deg_s -> _rad_s, _bar -> _pa, everything else as is.
A unit test holds these classes and the DBC in step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ResolverAngle:
    angle_rad: float
    rate_rad_s: float
    fom: int


@dataclass(frozen=True, slots=True)
class Pressures1:
    boom_head_pa: float
    boom_rod_pa: float
    arm_head_pa: float


@dataclass(frozen=True, slots=True)
class Pressures2:
    arm_rod_pa: float
    bucket_head_pa: float
    bucket_rod_pa: float


@dataclass(frozen=True, slots=True)
class Pressures3:
    pump1_pa: float
    pump2_pa: float
    pilot_pa: float


@dataclass(frozen=True, slots=True)
class ValveCmd1:
    boom_up_ma: float
    boom_down_ma: float
    arm_in_ma: float
    enable: int


@dataclass(frozen=True, slots=True)
class ValveCmd2:
    arm_out_ma: float
    bucket_curl_ma: float
    bucket_dump_ma: float
    enable: int


@dataclass(frozen=True, slots=True)
class ValveFb1:
    boom_up_ma: float
    boom_down_ma: float
    arm_in_ma: float
    cmd_timeout: int
    not_armed: int
    e2e_error: int


@dataclass(frozen=True, slots=True)
class ValveFb2:
    arm_out_ma: float
    bucket_curl_ma: float
    bucket_dump_ma: float
    cmd_timeout: int
    not_armed: int
    e2e_error: int


@dataclass(frozen=True, slots=True)
class CtrlHeartbeat:
    state: int
    fault_bits: int
    max_period_us: int
    overrun_count: int


@dataclass(frozen=True, slots=True)
class SimHeartbeat:
    state: int
    scenario_id: int
    sim_time_ms: int


@dataclass(frozen=True, slots=True)
class SensorsFd:
    """CAN FD: every sensor in one frame (boom, arm, bucket, swing; chambers, pumps, pilot)."""
    boom_angle_rad: float
    boom_rate_rad_s: float
    arm_angle_rad: float
    arm_rate_rad_s: float
    bucket_angle_rad: float
    bucket_rate_rad_s: float
    swing_angle_rad: float
    swing_rate_rad_s: float
    boom_fom: int
    arm_fom: int
    bucket_fom: int
    swing_fom: int
    boom_head_pa: float
    boom_rod_pa: float
    arm_head_pa: float
    arm_rod_pa: float
    bucket_head_pa: float
    bucket_rod_pa: float
    pump1_pa: float
    pump2_pa: float
    pilot_pa: float


@dataclass(frozen=True, slots=True)
class ValveCmdFd:
    """CAN FD: the six coil set points in one frame."""
    boom_up_ma: float
    boom_down_ma: float
    arm_in_ma: float
    arm_out_ma: float
    bucket_curl_ma: float
    bucket_dump_ma: float
    enable: int


RECORD_OF_MESSAGE = {
    "ANG_BOOM": ResolverAngle, "ANG_ARM": ResolverAngle, "ANG_BUCKET": ResolverAngle, "ANG_SWING": ResolverAngle,
    "PRESS_1": Pressures1, "PRESS_2": Pressures2, "PRESS_3": Pressures3,
    "VALVE_CMD_1": ValveCmd1, "VALVE_CMD_2": ValveCmd2, "VALVE_FB_1": ValveFb1, "VALVE_FB_2": ValveFb2,
    "CTRL_HB": CtrlHeartbeat, "SIM_HB": SimHeartbeat,
    "SENSORS_FD": SensorsFd, "VALVE_CMD_FD": ValveCmdFd,
}

# which messages carry the per-cycle traffic, per message set (bus.fd selects "fd")
SENSOR_MESSAGES = {"classic": ("ANG_BOOM", "ANG_ARM", "ANG_BUCKET", "ANG_SWING", "PRESS_1", "PRESS_2", "PRESS_3"),
                   "fd": ("SENSORS_FD",)}
COMMAND_MESSAGES = {"classic": ("VALVE_CMD_1", "VALVE_CMD_2"), "fd": ("VALVE_CMD_FD",)}
SLOW_MESSAGES = ("VALVE_FB_1", "VALVE_FB_2", "CTRL_HB", "SIM_HB")   # their own DBC cycle time, both sets


def message_set(bus_cfg: dict) -> str:
    return "fd" if bus_cfg.get("fd") else "classic"

ENABLE_ENERGISE = 0xA  # VALVE_CMD enable nibble that lets the driver energise coils

# wire-unit suffix -> (SI suffix, factor from wire to SI)
UNIT_SUFFIXES = (("_deg_s", "_rad_s", math.pi / 180.0), ("_deg", "_rad", math.pi / 180.0), ("_bar", "_pa", 1.0e5))


def si_name(signal: str) -> tuple[str, float]:
    for wire, si, factor in UNIT_SUFFIXES:
        if signal.endswith(wire):
            return signal[: -len(wire)] + si, factor
    return signal, 1.0
