"""Schema of config/excavator.yaml, shared by the simulator and the controller."""
from __future__ import annotations

from pathlib import Path

from drivers.config import LOG_BUDGET_SCHEMA, Bool, Choice, Num, Overrides, Text, Vec, check_log_budget, load_yaml, set_path, validate

POS = Num(0.0)


class FaultList:
    """Scenario faults: a list of {kind, message, at_s, duration_s}; the simulator checks the kinds."""

    def check(self, key, value):
        from drivers.errors import ConfigError
        if not isinstance(value, list):
            raise ConfigError(key, value, "a list of {kind, message, at_s, duration_s} faults")
        for i, f in enumerate(value):
            if not isinstance(f, dict) or "kind" not in f or set(f) - {"kind", "message", "at_s", "duration_s"}:
                raise ConfigError(f"{key}[{i}]", f, "a mapping with kind and optionally message, at_s, duration_s")
        return [dict(f) for f in value]


class WaypointList:
    """At least two [t_s, x_m, y_m, attitude_deg, swing_deg] rows with increasing times from 0."""

    def check(self, key, value):
        from drivers.errors import ConfigError
        if not isinstance(value, list) or len(value) < 2:
            raise ConfigError(key, value, "a list of at least 2 [t_s, x_m, y_m, attitude_deg, swing_deg] rows")
        rows = [Vec(5, -360.0, 360.0).check(f"{key}[{i}]", v) for i, v in enumerate(value)]
        if rows[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
            raise ConfigError(key, [r[0] for r in rows], "times that start at 0 and increase")
        return rows


class GravityGroups:
    """The six identified gravity groups P1, Q1, P2, Q2, P3, Q3 (kg m), or {} for none."""
    NAMES = ("P1", "Q1", "P2", "Q2", "P3", "Q3")

    def check(self, key, value):
        from drivers.errors import ConfigError
        if value in ({}, None):
            return {}
        if not isinstance(value, dict) or set(value) != set(self.NAMES):
            raise ConfigError(key, value, "{} or all six identified groups " + ", ".join(self.NAMES) + " (kg m)")
        return {n: Num(-1e6, 1e6).check(f"{key}.{n}", value[n]) for n in self.NAMES}


class PathOrEmpty:
    def check(self, key, value):
        from drivers.errors import ConfigError
        if not isinstance(value, str):
            raise ConfigError(key, value, "a file path, or '' for none")
        return value


class PoseList:
    """A list of at least two [boom, arm, bucket] joint-angle triples in degrees."""

    def check(self, key, value):
        from drivers.errors import ConfigError
        if not isinstance(value, list) or len(value) < 2:
            raise ConfigError(key, value, "a list of at least 2 [boom, arm, bucket] poses in degrees")
        return [Vec(3, -180.0, 180.0).check(f"{key}[{i}]", v) for i, v in enumerate(value)]
NZ = Num(1e-12)
J3 = ("boom", "arm", "bucket")


def _per_joint(spec) -> dict:
    return {j: spec for j in J3}


_LINK = {"length_m": Num(0.1, 20.0), "mass_kg": Num(1.0, 1e5), "com_m": Vec(2, -10.0, 10.0),
         "izz_com_kg_m2": Num(0.0, 1e6)}
_CYL = {"count": Num(1, 4, integer=True), "bore_m": Num(0.01, 1.0), "rod_m": Num(0.005, 1.0),
        "stroke_m": Num(0.05, 5.0), "min_length_m": Num(0.1, 10.0)}
_GAINS = {"mbar_s2_m": Num(1e-5, 10.0), "omega_rad_s": Num(0.1, 100.0), "zeta": Num(0.1, 5.0),
          "kw": Num(0.0, 1.0), "phi": Num(1e-4, 10.0), "deadzone": Num(0.0, 0.9),
          "lag_comp": Num(0.0, 0.9), "pressure_damping": Num(-1.0, 1.0)}

SCHEMA = {
    "bus": {"interface": Choice(("socketcan", "udp_multicast", "virtual")), "channel": Text(),
            "port": Num(1, 65535, integer=True), "receive_buffer_bytes": Num(65536, 1 << 28, integer=True),
            "kernel_filters": Bool(), "own_filter": Bool(), "fd": Bool()},
    "machine": {
        "links": _per_joint(_LINK),
        "cylinders": _per_joint(_CYL),
        "pin_geometry": {
            "boom": {"A_m": Vec(2, -5.0, 5.0), "rB_m": Num(0.1, 10.0), "aB_deg": Num(-180.0, 180.0)},
            "arm": {"rC_m": Num(0.1, 10.0), "aC_deg": Num(-360.0, 360.0), "rD_m": Num(0.1, 5.0),
                    "aD_deg": Num(-360.0, 360.0)},
            "bucket": {"E_base": {"r_m": Num(0.05, 5.0), "a_deg": Num(-180.0, 180.0)},
                       "K_guide_pivot_m": Vec(2, -10.0, 10.0), "l_guide_KJ_m": Num(0.05, 5.0),
                       "l_connect_JN_m": Num(0.05, 5.0),
                       "N_on_bucket": {"r_m": Num(0.05, 5.0), "a_deg": Num(-360.0, 360.0)},
                       "J_branch": Choice(("upper", "lower"))},
        },
        "swing": {"inertia_kg_m2": Num(1.0, 1e7), "brake_damping_n_m_s": POS},
    },
    "hydraulics": {
        "rho_kg_m3": Num(500.0, 1200.0), "bulk_modulus_pa": Num(1e7, 1e10),
        "tank_pressure_pa": Num(0.0, 5e6), "pilot_supply_pa": Num(0.0, 1e7), "orifice_cd": Num(0.1, 1.0), "laminar_band_pa": Num(1e3, 1e7),
        "pump": {"q_max_m3_s": Num(1e-5, 0.1), "q_min_m3_s": Num(1e-6, 0.1), "regulator_tau_s": Num(1e-3, 5.0),
                 "power_limit_w": Num(1e3, 1e7), "line_volume_m3": Num(1e-5, 0.1), "negacon_area_m2": NZ,
                 "control": Choice(("positive_flow", "negative_flow"))},
        "main_relief_pa": Num(1e6, 1e8), "port_relief_pa": Num(1e6, 1e8), "relief_override_pa": Num(1e4, 1e7),
        "leak_coeff_m3_s_pa": POS,
        "chamber_dead_volume_m3": _per_joint(Num(1e-5, 0.1)),
        "valve": {"overlap_frac": Num(0.0, 0.9), "bypass_closed_frac": _per_joint({"extend": Num(0.05, 1.0), "retract": Num(0.05, 1.0)}), "bypass_exponent": Num(0.5, 6.0),
                  "meter_in_max_m2": _per_joint(NZ), "meter_out_head_max_m2": _per_joint(NZ),
                  "meter_out_rod_max_m2": _per_joint(NZ),
                  "bypass_max_m2": NZ, "makeup_m2": NZ, "area_exponent": Num(0.5, 4.0),
                  "arm_confluence_frac": Num(0.0, 2.0), "boom_confluence_frac": Num(0.0, 2.0),
                  "arm_confluence_priority_orifice_m2": Num(0.0, 1e-2)},
        "eppr": {"threshold_current_a": Num(0.0, 2.0), "full_current_a": Num(0.01, 3.0),
                 "max_pressure_pa": Num(1e5, 1e7), "tau_s": Num(1e-4, 1.0)},
        "spool": {"crack_pressure_pa": POS, "full_pressure_pa": Num(1e4, 1e7),
                  "natural_freq_rad_s": Num(1.0, 1000.0), "damping": Num(0.05, 5.0)},
    },
    "friction": {"coulomb_n": _per_joint(POS), "static_n": _per_joint(POS), "viscous_n_s_m": _per_joint(POS),
                 "stribeck_velocity_m_s": NZ, "tanh_velocity_m_s": NZ},
    "end_stops": {"stiffness_n_m": NZ, "damping_n_s_m": POS},
    "ground": {"contact": Bool(), "stiffness_n_m": NZ, "damping_n_s_m": POS, "friction_coeff": Num(0.0, 2.0),
               "friction_velocity_m_s": NZ, "surface_offset_m": Num(-1.0, 1.0)},
    "plant_variants": Overrides(absent_is_empty=True),
    "machines": Overrides(absent_is_empty=True),
    "protocols": Overrides(absent_is_empty=True),
    "digging": {"waypoints": WaypointList()},
    "faults": FaultList(),
    "identification": {"poses_deg": PoseList(), "move_s": Num(0.2, 60.0), "settle_s": Num(0.0, 60.0), "hold_s": Num(0.2, 60.0),
                       "sample_s": Num(0.05, 60.0), "cond_limit": Num(1.0, 1e12),
                       "pressure_full_scale_pa": Num(1e6, 1e9), "creep_drag": Bool(),
                       "recursive": {"online": Bool(), "memory_s": Num(0.05, 600.0), "memory_max_s": Num(0.05, 3600.0),
                                     "filter_hz": Num(0.01, 10.0),
                                     "friction_speed_m_s": Num(1e-5, 1.0), "torque_noise_nm": Vec(3, 1e-3, 1e7),
                                     "warmup_s": Num(0.0, 60.0), "model_refresh_s": Num(0.001, 60.0),
                                     "prior_mass_std_kg": Num(1.0, 1e6), "prior_moment_std_kg_m": Num(1.0, 1e6),
                                     "prior_coulomb_std_n": Num(1.0, 1e8), "prior_viscous_std_n_s_m": Num(1.0, 1e9),
                                     "reset_sigma": Num(1.0, 1e6), "reset_after_s": Num(0.0, 60.0),
                                     "reset_holdoff_s": Num(0.0, 3600.0),
                                     "tolerance": Num(1e-4, 1.0), "change_at_s": Num(0.0, 3600.0),
                                     "change_variant": Text(),
                                     "motion": {"shift_deg": Vec(3, -90.0, 90.0), "amplitude_deg": Vec(3, 0.0, 90.0),
                                                "period_s": Vec(3, 0.5, 600.0), "move_s": Num(0.0, 600.0),
                                                "ramp_s": Num(0.01, 600.0), "duration_s": Num(1.0, 3600.0)}}},
    "sensors": {"seed": Num(0, 2**32 - 1, integer=True), "resolver_resolution_deg": POS,
                "resolver_noise_deg": POS, "rate_noise_deg_s": POS, "rate_filter_tau_s": POS,
                "pressure_noise_pa": POS},
    "simulation": {"plant_rate_hz": Num(100, 100000, integer=True), "ecu_rate_hz": Num(50, 5000, integer=True),
                   "sensor_period_s": Num(0.001, 1.0), "feedback_period_s": Num(0.001, 10.0),
                   "heartbeat_period_s": Num(0.001, 10.0), "duration_s": Num(0.0, 86400.0),
                   "valve_driver_timeout_s": Num(0.005, 5.0),
                   "sched_fifo_priority": Num(0, 99, integer=True), "cpu": Num(-1, 1023, integer=True),
                   "initial_pose": Choice(("start_of_line", "joints")),
                   "initial_joints_deg": Vec(3, -180.0, 180.0), "scenario_id": Num(0, 4095, integer=True),
                   "fault_control_port": Num(0, 65535, integer=True), "plant_change_variant": Text(),
                   "plant_change_after_run_s": Num(0.0, 86400.0)},
    "trajectory": {"start_tip_m": Vec(2, -15.0, 15.0), "incline_deg": Num(-60.0, 60.0),
                   "distance_m": Num(0.01, 10.0), "duration_s": Num(0.1, 120.0), "ramp_s": Num(0.0, 60.0),
                   "bucket_attitude_deg": Num(-360.0, 360.0), "hold_after_s": Num(0.0, 86400.0),
                   "task": Choice(("line", "identification_poses", "slow_motion"))},
    "controller": {
        "period_s": Num(0.0005, 0.1), "law": Choice(("tdc", "tdcsa_pdss", "tdcsa_iss", "pid")),
        **_per_joint(_GAINS),
        "pid": _per_joint({"kp": Num(0.0, 1e3), "ki": Num(0.0, 1e4), "kd": Num(0.0, 1e2)}),
        "load_ff": {"mode": Choice(("off", "velocity", "model")), "gravity_groups": GravityGroups(),
                    "groups_file": PathOrEmpty(), "meter_out_head_max_m2": _per_joint(NZ),
                    "meter_out_rod_max_m2": _per_joint(NZ), "pumps_extending": _per_joint(Num(1, 2, integer=True)),
                    "pump_q_max_m3_s": Num(1e-5, 0.1), "orifice_k": Num(1e-4, 1.0), "tank_pressure_pa": Num(0.0, 5e6),
                    "area_exponent": Num(0.5, 4.0), "gain": _per_joint(Num(0.0, 5.0)), "lead_s": Num(0.0, 1.0), "share_pump2": Num(0.0, 1.0),
                    "open_centre": {"enabled": Bool(), "meter_in_max_m2": _per_joint(NZ), "bypass_max_m2": NZ,
                                    "bypass_closed_frac": _per_joint({"extend": Num(0.05, 1.0), "retract": Num(0.05, 1.0)}),
                                    "bypass_exponent": Num(0.5, 6.0), "negacon_area_m2": NZ, "overlap_frac": Num(0.0, 0.9),
                                    "pump_q_min_m3_s": Num(1e-6, 0.1), "pump_power_limit_w": Num(1e3, 1e7),
                                    "pump_control": Choice(("positive_flow", "negative_flow")),
                                    "boom_confluence_frac": Num(0.0, 2.0), "relief_pa": Num(1e6, 1e8),
                                    "laminar_band_pa": Num(1e3, 1e7)}},
        "deadzone_band": Num(1e-4, 0.5), "pressure_damping_hz": Num(0.01, 50.0), "lag_comp_release_m_s": Num(1e-4, 1.0),
        "lag_comp_decay_s": Num(1e-3, 10.0),
        "lag_comp_release": Choice(("speed", "pressure")), "lag_comp_pressure_margin_pa": Num(0.0, 1e7), "accel_filter_hz": Num(0.5, 200.0),
        "tde_delay_s": Num(0.0, 0.1),
        "max_current_ma": Num(0.0, 2000.0),
        "spool_map": {"crack_current_ma": Num(0.0, 2000.0), "full_stroke_current_ma": Num(1.0, 2000.0)},
        "start_tolerance_m": Num(0.001, 5.0), "sensor_timeout_cycles": Num(1, 1000, integer=True),
        "stuck_sensor_s": Num(0.02, 10.0),
        "valve_fb_timeout_s": Num(0.02, 10.0), "valve_arm_timeout_s": Num(0.01, 60.0),
        "ready_hold_s": Num(0.0, 60.0), "exit_on_done": Bool(), "max_overruns_in_row": Num(1, 10000, integer=True),
        "compiled_step": Bool(),
    },
    "realtime": {"sched_fifo_priority": Num(0, 99, integer=True), "cpu": Num(-1, 1023, integer=True),
                 "gc_freeze": Bool(), "gc_scheduled": Bool(), "mlockall": Bool(), "cpu_dma_latency_zero": Bool(),
                 "time_scale": Num(1.0, 100.0), "prewarm_us": Num(0, 100_000, integer=True)},
    "logging": {"directory": Text(), "flush_period_s": Num(0.001, 0.1), "queue_records": Num(100, 10**7, integer=True),
                "enabled": Bool(), **LOG_BUDGET_SCHEMA},
}


def _groups_from_file(path: str) -> dict:
    """gravity_parameters from a file `firmware-py identify` wrote."""
    from drivers.errors import ConfigError
    import yaml
    try:
        with open(path) as fh:
            doc = yaml.safe_load(fh) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError("controller.load_ff.groups_file", path, f"a readable YAML file from firmware-py identify ({exc})")
    gp = doc.get("gravity_parameters") if isinstance(doc, dict) else None
    if not isinstance(gp, dict):
        raise ConfigError("controller.load_ff.groups_file", path, "a file with a gravity_parameters mapping (firmware-py identify)")
    return GravityGroups().check("controller.load_ff.groups_file", {n: gp.get(n) for n in GravityGroups.NAMES})


def _check_overlay(cfg: dict, where: str, overrides: dict) -> None:
    """The config with a named set of dotted-key overrides applied must itself be valid; the
    error names the set and the key."""
    from drivers.errors import ConfigError
    varied = cfg
    try:
        for key, value in overrides.items():
            varied = set_path(varied, key, value)
        validate({**varied, "plant_variants": {}, "machines": {}, "protocols": {}}, SCHEMA)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc.key}", exc.value, exc.allowed) from None


def load(path: str | Path) -> dict:
    cfg = load_yaml(path, SCHEMA)
    return check(cfg)


def check(cfg: dict) -> dict:
    """Schema plus the cross-field rules a single key cannot express."""
    from drivers.errors import ConfigError
    cfg = validate(cfg, SCHEMA)
    check_log_budget(cfg["logging"])
    c = cfg["controller"]
    if c["spool_map"]["full_stroke_current_ma"] <= c["spool_map"]["crack_current_ma"]:
        raise ConfigError("controller.spool_map.full_stroke_current_ma", c["spool_map"]["full_stroke_current_ma"],
                          f"more than crack_current_ma ({c['spool_map']['crack_current_ma']})")
    if c["spool_map"]["full_stroke_current_ma"] > c["max_current_ma"]:
        raise ConfigError("controller.spool_map.full_stroke_current_ma", c["spool_map"]["full_stroke_current_ma"],
                          f"at most controller.max_current_ma ({c['max_current_ma']})")
    ff = c["load_ff"]
    if ff["groups_file"] and not ff["gravity_groups"]:
        ff["gravity_groups"] = _groups_from_file(ff["groups_file"])
    if ff["mode"] == "model" and not ff["gravity_groups"]:
        raise ConfigError("controller.load_ff.gravity_groups", {}, "the six identified groups for mode model "
                          "(firmware-py identify writes them; give them here or in groups_file)")
    t = cfg["trajectory"]
    if 2 * t["ramp_s"] >= t["duration_s"]:
        raise ConfigError("trajectory.ramp_s", t["ramp_s"], f"less than duration_s/2 ({t['duration_s'] / 2})")
    for name, ov in cfg["plant_variants"].items():
        for key in ov:
            if key.split(".")[0] in ("plant_variants", "machines", "controller", "trajectory"):
                raise ConfigError(f"plant_variants.{name}", key, "keys of the plant (machine, hydraulics, friction, ground, ...), "
                                  "not of the controller or the task: a variant must leave the gains alone")
        _check_overlay(cfg, f"plant_variants.{name}", ov)
    for name, ov in cfg["machines"].items():
        for key in ov:
            top = key.split(".")[0]
            if top in ("plant_variants", "machines", "trajectory") or (
                    top == "controller" and not key.startswith(("controller.load_ff.", "controller.pid"))):
                raise ConfigError(f"machines.{name}", key, "keys of the plant, of the controller's valve datasheet "
                                  "(controller.load_ff.*) and of the conventional baseline commissioned on it "
                                  "(controller.pid*), not of the paper laws' gains or the task")
        _check_overlay(cfg, f"machines.{name}", ov)
    for name, ov in cfg["protocols"].items():
        for key in ov:
            if not key.startswith("controller.") or key == "controller.law":
                raise ConfigError(f"protocols.{name}", key, "keys of the controller (controller.*) other than "
                                  "controller.law: a protocol runs all three laws on the same plant and task")
        _check_overlay(cfg, f"protocols.{name}", ov)
    if cfg["realtime"]["prewarm_us"] * 1e-6 >= c["period_s"] / 2:
        raise ConfigError("realtime.prewarm_us", cfg["realtime"]["prewarm_us"],
                          f"less than half the control period ({c['period_s'] / 2 * 1e6:.0f} us)")
    s = cfg["simulation"]
    if c["valve_fb_timeout_s"] <= s["feedback_period_s"]:
        raise ConfigError("controller.valve_fb_timeout_s", c["valve_fb_timeout_s"],
                          "more than the valve driver's status period, simulation.feedback_period_s "
                          f"({s['feedback_period_s']})")
    if s["plant_rate_hz"] % s["ecu_rate_hz"]:
        raise ConfigError("simulation.plant_rate_hz", s["plant_rate_hz"],
                          f"a multiple of simulation.ecu_rate_hz ({s['ecu_rate_hz']})")
    h = cfg["hydraulics"]["pump"]
    if h["q_min_m3_s"] >= h["q_max_m3_s"]:
        raise ConfigError("hydraulics.pump.q_min_m3_s", h["q_min_m3_s"], f"less than q_max_m3_s ({h['q_max_m3_s']})")
    return cfg
