"""The compiled RUN step (firmware_py/control/run_step.py) against the pure classes it stands for:
whole closed-loop runs in lockstep, once with `controller.compiled_step: false` (the classes in
the interpreter) and once with it on, every cycle's currents, state, fault bits, log values,
sent frames, received frames' outcomes and decoded inputs (the compiled receiver,
drivers/can/fast_receiver.py, comes with the same switch) compared for exact equality — every law, the model feed-forward on the digging pass,
the identification poses (valves-neutral holds), the 1 kHz set (L = 10 cycles), a gain reload in
mid-run and the stuck-sensor and non-finite faults."""
import math

import pytest

from drivers import excavator_config
from drivers.geometry import FrontGeometry
from firmware_py.core import ControllerCore
from firmware_py.excavator import F_NON_FINITE, F_STUCK, FAULT, RUN
from firmware_py.ident.gravity import true_parameters
from firmware_py.trajectory.digging import DiggingPass
from rig.cells import with_overrides
from rig.compensation import machine_config
from rig.identify import pose_sequence
from sim_hil.lockstep import run_lockstep
from tests.conftest import CONFIG, DBC, ROOT


def _plain(d) -> dict:
    return {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in dict(d).items()}


def _record(cfg, reference=None, tamper=None, at_run_cycle=None, max_s=None):
    """Every cycle's (currents, state, fault bits, log values, sent frames); tamper(inp, k_run)
    may change the inputs, at_run_cycle(app, k_run) may act on the controller."""
    rows = []

    class Recorder(ControllerCore):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            read = self.hw.read

            def tampered(overrun):
                inp, frames = read(overrun)
                if tamper and self.app.state == RUN:
                    tamper(inp, self.app.k_run)
                return inp, frames
            self.hw.read = tampered

        def cycle(self, overrun=False):
            if at_run_cycle and self.app.state == RUN:
                at_run_cycle(self.app, self.app.k_run)
            inp, out, rx, tx = super().cycle(overrun)
            rows.append((out.currents_ma, out.state, out.fault_bits, _plain(out.diag), [(f[0], bytes(f[1])) for f in tx],
                         [(f[0], f[2], f[3]) for f in rx],
                         [repr(v) for v in inp.angle_rad + inp.rate_rad_s + inp.pressure_pa],   # NaN == NaN here
                         inp.missed_cycles))
            return inp, out, rx, tx

        @property
        def finished(self):
            return self.app.state == FAULT or super().finished

    duration = reference.duration_s if reference is not None else cfg["trajectory"]["duration_s"]
    res = run_lockstep(cfg, str(DBC), lambda bus, codec: Recorder(cfg, bus, codec, reference=reference),
                       max_s=max_s or duration + cfg["trajectory"]["hold_after_s"] + 4.0)
    return rows, res["node"].app


def _both(cfg, **kw):
    a, app_a = _record(with_overrides(cfg, {"controller.compiled_step": False}), **kw)
    b, app_b = _record(with_overrides(cfg, {"controller.compiled_step": True}), **kw)
    assert app_b.compiled and not app_a.compiled
    return a, b, app_a, app_b


def _assert_identical(a, b):
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b)):
        if x != y:
            diff = {key: (x[3][key], y[3].get(key)) for key in x[3] if x[3][key] != y[3].get(key)}
            pytest.fail(f"cycle {k} differs: currents {x[0]} vs {y[0]}, state {x[1]} vs {y[1]}, log values {diff}")


@pytest.fixture(scope="module")
def cfg():
    return excavator_config.load(CONFIG)


@pytest.mark.parametrize("law,incline,contact,variant", [
    ("tdcsa_iss", 0.0, False, ""), ("tdcsa_iss", 30.0, True, ""), ("tdcsa_pdss", -30.0, False, ""),
    ("tdc", 30.0, False, ""), ("pid", 0.0, False, ""),
    # the weak pump holds the arm at full stroke for about 1 s: the ISS integral's conditional integration
    ("tdcsa_iss", 30.0, True, "pump_minus_20pct")])
def test_straight_line_is_bit_identical(cfg, law, incline, contact, variant):
    a, b, app_a, app_b = _both(with_overrides(cfg, {"controller.law": law, "trajectory.incline_deg": incline,
                                                    "ground.contact": contact, **cfg["plant_variants"].get(variant, {})}))
    _assert_identical(a, b)
    assert app_b.reason == app_a.reason == "straight line finished"
    assert sum(1 for r in b if r[1] == RUN) > 800              # the step really ran
    assert app_b.chatter() == app_a.chatter()
    if variant:
        assert any(abs(r[3]["u"][1]) >= 1.0 for r in b if r[1] == RUN and "u" in r[3])   # the arm did saturate


@pytest.mark.parametrize("machine", ["", "open_centre"])
def test_model_feed_forward_on_the_digging_pass_is_bit_identical(cfg, machine):
    # open_centre: the open-centre valve map's table and the commissioned PID's derivative term
    c = with_overrides(machine_config(cfg, machine), {"controller.law": "pid", "controller.load_ff.mode": "model",
                                                      "controller.load_ff.gravity_groups": true_parameters(cfg["machine"])})
    dig = DiggingPass(FrontGeometry.from_config(c["machine"]), c["digging"]["waypoints"])
    a, b, _, _ = _both(c, reference=dig)
    _assert_identical(a, b)
    assert any(r[3].get("u_ff") and any(r[3]["u_ff"]) for r in b)      # the model branch was used


def test_identification_poses_with_neutral_holds_are_bit_identical(cfg):
    seq = pose_sequence(cfg)
    a, b, _, app_b = _both(cfg, reference=seq)
    _assert_identical(a, b)
    assert sum(1 for r in b if r[3].get("neutral")) > 100


def test_one_kilohertz_set_with_a_ten_cycle_delay_is_bit_identical():
    c = excavator_config.load(ROOT / "config" / "rig-fd-1khz.yaml")
    a, b, app_a, app_b = _both(c)
    assert app_b.tde_cycles == 10
    _assert_identical(a, b)


def test_a_gain_reload_in_mid_run_is_bit_identical(cfg):
    changed = with_overrides(cfg, {"controller.boom.omega_rad_s": 6.0, "controller.arm.kw": 0.05,
                                   "controller.deadzone_band": 0.01})["controller"]

    def reload(app, k_run):
        if k_run == 300:
            app.reconfigure(changed)
    a, b, _, _ = _both(cfg, at_run_cycle=reload)
    _assert_identical(a, b)


def test_stuck_resolver_faults_on_the_same_cycle(cfg):
    frozen = {}      # the boom angle at RUN cycle 250 (the same in both runs: they are compared up to there)

    def freeze(inp, k_run):
        if k_run >= 250:
            inp.angle_rad[0] = frozen.setdefault("q", inp.angle_rad[0])
    a, b, app_a, app_b = _both(cfg, tamper=freeze)
    _assert_identical(a, b)
    assert app_b.fault_bits & F_STUCK and app_b.reason == app_a.reason
    assert "ANG_BOOM frozen for 20 cycles" in app_b.reason


def test_non_finite_output_faults_on_the_same_cycle(cfg):
    def poison(inp, k_run):
        if k_run == 200:
            inp.rate_rad_s[1] = math.nan
    a, b, app_a, app_b = _both(cfg, tamper=poison)
    _assert_identical(a, b)
    assert app_b.fault_bits & F_NON_FINITE and app_b.reason == app_a.reason
    assert all(c == 0.0 for c in b[-1][0])
