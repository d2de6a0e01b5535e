"""Schema of config/aerial.yaml (virtual PX4 vehicles; the collaborative controller adds its own)."""
from __future__ import annotations

import ipaddress
from pathlib import Path

from drivers.config import LOG_BUDGET_SCHEMA, Bool, Choice, Num, Text, Vec, check_log_budget, load_yaml, validate
from drivers.errors import ConfigError


class VehicleList:
    """1..16 vehicles, each {mass_kg, start_ned_m}."""

    def check(self, key, value):
        if not isinstance(value, list) or not 1 <= len(value) <= 16:
            raise ConfigError(key, value, "a list of 1 to 16 vehicles {mass_kg, start_ned_m}")
        spec = {"mass_kg": Num(0.1, 100.0), "start_ned_m": Vec(3, -1e4, 1e4)}
        out = [validate(v, spec, f"{key}[{i}]") for i, v in enumerate(value)]
        for i, v in enumerate(out):
            if v["start_ned_m"][2] > 0.0:
                raise ConfigError(f"{key}[{i}].start_ned_m[2]", v["start_ned_m"][2], "<= 0 (NED: down is positive; 0 is the ground)")
        return out


class GainList:
    """One entry per vehicle: a mapping checked against `spec`, or (spec = 1) a positive number."""

    def __init__(self, spec):
        self.spec = spec

    def check(self, key, value):
        if not isinstance(value, list) or not value:
            raise ConfigError(key, value, "a list with one entry per vehicle")
        if self.spec == 1:
            return [Num(0.01, 1000.0).check(f"{key}[{i}]", v) for i, v in enumerate(value)]
        return [validate(v, self.spec, f"{key}[{i}]") for i, v in enumerate(value)]


class AttitudeLead:
    """The lead that makes up for the vehicles' attitude-loop lag: seconds in [0, 1] (0 = off), or
    `from_vehicle`: 1 / MC_ROLL_P and 1 / MC_PITCH_P as each vehicle reports them over MAVLink."""

    def check(self, key, value):
        if value == "from_vehicle":
            return value
        if isinstance(value, str):
            raise ConfigError(key, value, "a number of seconds in [0.0, 1.0] (0 = off) or from_vehicle")
        return Num(0.0, 1.0).check(key, value)


LINK_FAULT_KINDS = ("telemetry_drop", "inbound_drop", "garbage", "nan_position", "forged_setpoint")


def check_link_fault(spec, where: str, n_vehicles: int) -> dict:
    """One link fault of the virtual vehicles (sim_hil/multicopter/faults.py), checked."""
    if not isinstance(spec, dict):
        raise ConfigError(where, spec, "a mapping {kind, vehicle, at_s, duration_s[, message]}")
    unknown = sorted(set(spec) - {"kind", "vehicle", "at_s", "duration_s", "message"})
    if unknown:
        raise ConfigError(f"{where}.{unknown[0]}", spec[unknown[0]], "one of kind, vehicle, at_s, duration_s, message")
    kind = spec.get("kind")
    if kind not in LINK_FAULT_KINDS:
        raise ConfigError(f"{where}.kind", kind, "one of " + ", ".join(LINK_FAULT_KINDS))
    v = spec.get("vehicle", 0)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < n_vehicles:
        raise ConfigError(f"{where}.vehicle", v, f"a vehicle index 0..{n_vehicles - 1}")
    out = {"kind": kind, "vehicle": v, "message": spec.get("message", "")}
    for k in ("at_s", "duration_s"):
        x = spec.get(k, 0.0)
        if isinstance(x, bool) or not isinstance(x, (int, float)) or x < 0:
            raise ConfigError(f"{where}.{k}", x, "a number of seconds >= 0")
        out[k] = float(x)
    from pymavlink.dialects.v20 import common as mav
    if out["message"] and not hasattr(mav, f"MAVLINK_MSG_ID_{out['message']}"):
        raise ConfigError(f"{where}.message", out["message"], "a MAVLink common message name, e.g. LOCAL_POSITION_NED")
    return out


class FaultList:
    """Link faults of the virtual vehicles (sim_hil/multicopter/faults.py); checked there, per
    entry, once the number of vehicles is known."""

    def check(self, key, value):
        if not isinstance(value, list):
            raise ConfigError(key, value, "a list of faults {kind, vehicle, at_s, duration_s[, message]}")
        return value


class SigningKey:
    """'' (signing off) or a 32-byte MAVLink 2 signing key as 64 hex digits."""

    def check(self, key, value):
        from drivers.mavlink_signing import key_from_hex
        if not isinstance(value, str):
            raise ConfigError(key, value, "'' or 64 hex digits (a 32-byte MAVLink signing key)")
        if value == "<redacted>":
            return value          # as logged; replay asks for the key
        try:
            key_from_hex(value)
        except ValueError as exc:
            raise ConfigError(key, f"{len(value)} characters", f"'' or 64 hex digits ({exc})") from None
        return value


class BindAddress:
    """The address both sides bind and talk on: the IPv4 address of one interface (the sockets
    are IPv4).  A wildcard (0.0.0.0) is refused: it would listen on every network of the machine."""

    def check(self, key, value):
        try:
            addr = ipaddress.IPv4Address(value)
        except (TypeError, ValueError):
            raise ConfigError(key, value, "the IPv4 address of one interface, e.g. 127.0.0.1") from None
        if addr.is_unspecified:
            raise ConfigError(key, value, "the address of one interface (127.0.0.1 by default), not a wildcard "
                                          "that listens on every network")
        return value


class SigningKeyFile:
    """'' or the path of a MAVLink signing key file (drivers/mavlink_signing.py: a relative name
    is a systemd credential under $CREDENTIALS_DIRECTORY when there is one); the file is read
    and checked here, so a missing, unreadable, open or malformed key refuses the configuration."""

    def check(self, key, value):
        from drivers.mavlink_signing import KEY_FILE_ALLOWED, key_file_path, read_key_file
        if not isinstance(value, str):
            raise ConfigError(key, value, f"'' or the path of {KEY_FILE_ALLOWED}")
        if value:
            try:
                read_key_file(key_file_path(value))
            except ValueError as exc:
                raise ConfigError(key, value, f"'' or the path of {KEY_FILE_ALLOWED} ({exc})") from None
        return value


class ParamTable:
    """PX4 parameter overrides: NAME -> number."""

    def check(self, key, value):
        if not isinstance(value, dict):
            raise ConfigError(key, value, "a mapping of PX4 parameter names to numbers")
        for k, v in value.items():
            if not isinstance(k, str) or not k.isupper() or isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{key}.{k}", v, "an upper-case PX4 parameter name with a number")
        return dict(value)


SCHEMA = {
    "link": {"host": BindAddress(), "allow_unsigned_beyond_loopback": Bool(),
             "vehicle_base_port": Num(1024, 65000, integer=True), "client_base_port": Num(1024, 65000, integer=True),
             "receive_buffer_bytes": Num(65536, 1 << 28, integer=True),
             "signing_key_hex": SigningKey(), "signing_key_file": SigningKeyFile()},
    "vehicles": VehicleList(),
    "airframe": {"wheelbase_m": Num(0.05, 5.0), "inertia_kg_m2": Vec(3, 1e-4, 100.0), "thrust_coeff": Num(1e-9, 1e-2),
                 "torque_coeff": Num(1e-12, 1e-3), "motor_tau_s": Num(1e-3, 1.0), "thrust_to_weight": Num(1.1, 10.0),
                 "drag_n_s_m": Num(0.0, 100.0),
                 "arm": {"mass_kg": Num(0.0, 10.0), "rest_body_m": Vec(3, -2.0, 2.0), "swing": Bool(),
                         "swing_amplitude_m": Vec(3, 0.0, 1.0), "swing_period_s": Num(0.1, 100.0)}},
    "environment": {"seed": Num(0, 2**32 - 1, integer=True), "wind_mean_n": Vec(3, -100.0, 100.0),
                    "wind_gust_n": Num(0.0, 100.0),
                    "nav_error": {"velocity_drift_m_s": Num(0.0, 10.0), "velocity_drift_tau_s": Num(0.01, 1e4),
                                  "position_pull_tau_s": Num(0.01, 1e4), "position_white_m": Num(0.0, 10.0),
                                  "velocity_white_m_s": Num(0.0, 10.0)}},
    "simulation": {"physics_rate_hz": Num(100, 10000, integer=True), "control_rate_hz": Num(50, 2000, integer=True),
                   "px4_params": ParamTable()},
    "controller": {"period_s": Num(0.001, 1.0), "telemetry_stale_s": Num(0.005, 5.0),
                   "max_overruns_in_row": Num(1, 1000, integer=True), "dcc_phi": Num(0.0, 100.0), "nominal_mass_kg": GainList(1),
                   "hover_thrust": Num(0.05, 0.95), "tilt_max_deg": Num(1.0, 80.0),
                   "ntsm": GainList({"mbar": Vec(3, 1e-4, 100.0), "alpha": Vec(3, 1e-3, 100.0), "beta": Vec(3, 1.0, 2.0),
                                     "gamma": Vec(3, 0.0, 1.0), "sigma1": Vec(3, 0.0, 1e3), "sigma2": Vec(3, 0.0, 1e3)}),
                   "pid": GainList({"mbar": Vec(3, 1e-4, 100.0), "kp": Vec(3, 0.0, 1e3), "ki": Vec(3, 0.0, 1e3),
                                    "kd": Vec(3, 0.0, 1e3)}),
                   "pid_form": Choice(("velocity", "position")), "extrapolate_telemetry": Bool(),
                   "attitude_lead_s": AttitudeLead()},
    "faults": FaultList(),
    "logging": {"directory": Text(), "flush_period_s": Num(0.001, 0.1), "queue_records": Num(100, 10**7, integer=True),
                **LOG_BUDGET_SCHEMA},
}


def load(path: str | Path) -> dict:
    return load_dict(load_yaml(path, SCHEMA))


def load_dict(cfg: dict) -> dict:
    cfg = validate(cfg, SCHEMA)
    check_log_budget(cfg["logging"])
    s = cfg["simulation"]
    n = len(cfg["vehicles"])
    for k in ("nominal_mass_kg", "ntsm", "pid"):
        if len(cfg["controller"][k]) != n:
            raise ConfigError(f"controller.{k}", len(cfg["controller"][k]), f"one entry per vehicle ({n})")
    for i, f in enumerate(cfg["faults"]):
        check_link_fault(f, f"faults[{i}]", n)
    if cfg["link"]["signing_key_hex"] and cfg["link"]["signing_key_file"]:
        raise ConfigError("link.signing_key_file", cfg["link"]["signing_key_file"],
                          "'' while link.signing_key_hex is set (one source for the key)")
    link = cfg["link"]
    if (not ipaddress.ip_address(link["host"]).is_loopback and not (link["signing_key_hex"] or link["signing_key_file"])
            and not link["allow_unsigned_beyond_loopback"]):
        raise ConfigError("link.host", link["host"], "a loopback address while signing is off: beyond it anyone on "
                          "that network could command the vehicles (set link.signing_key_file, or "
                          "link.allow_unsigned_beyond_loopback: true to accept that)")
    if s["physics_rate_hz"] % s["control_rate_hz"]:
        raise ConfigError("simulation.control_rate_hz", s["control_rate_hz"],
                          f"a divisor of physics_rate_hz ({s['physics_rate_hz']})")
    return cfg


def load_with(config_path: str | Path, overrides: dict) -> dict:
    """The file with --set overrides applied (each must name an existing key), re-checked whole."""
    from drivers.config import set_path
    cfg = load(config_path)
    for k, v in overrides.items():
        cfg = set_path(cfg, k, v)
    return load_dict(cfg)


def start(config_path: str, overrides: dict, role: str, software: dict, channels: dict, log_event):
    """Configuration (file + --set overrides, re-checked), then the MCAP writer, for an aerial
    process.  Returns (cfg, logger), or the exit code 2 after saying what was wrong."""
    import json

    from drivers.mcap_log import McapLogger, log_budget, run_log_path
    try:
        cfg = load_with(config_path, overrides)
    except ConfigError as exc:
        log_event("error", f"configuration refused: {exc}")
        return 2
    logged = json.loads(json.dumps(cfg))
    if logged["link"]["signing_key_hex"]:
        logged["link"]["signing_key_hex"] = "<redacted>"       # a secret stays out of the log
    try:
        logger = McapLogger(run_log_path(cfg["logging"]["directory"], role), channels,
                            {"config": {"resolved": json.dumps(logged), "path": str(config_path)}, "software": software},
                            cfg["logging"]["flush_period_s"], cfg["logging"]["queue_records"],
                            *log_budget(cfg["logging"]))
    except ConfigError as exc:
        log_event("error", f"configuration refused: {exc}")
        return 2
    return cfg, logger
