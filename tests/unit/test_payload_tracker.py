"""The recursive estimators' parts: the RLS core, the payload tracker's handling of readings,
the slow motion's stroke check, and the convergence measure."""
import math

import numpy as np
import pytest

from drivers.geometry import FrontGeometry
from firmware_py.ident.gravity import NAMES, IdentificationError, true_parameters
from firmware_py.ident.payload import PayloadTracker
from firmware_py.ident.rls import Rls
from firmware_py.trajectory.excitation import SlowWaves
from rig.identify import converged_at, payload_truth, slow_motion


def test_rls_recovers_a_line_and_follows_a_step():
    rng = np.random.default_rng(3)
    rls = Rls([0.0, 0.0], [1e6, 1e6], forgetting=0.98)
    for _ in range(400):
        x = rng.uniform(-1, 1)
        rls.update([1.0, x], 2.0 + 3.0 * x)
    assert rls.theta == pytest.approx([2.0, 3.0], abs=1e-6)
    for _ in range(400):                       # the slope steps to -1: forgetting lets it follow
        x = rng.uniform(-1, 1)
        rls.update([1.0, x], 2.0 - 1.0 * x)
    # what is left of the old slope weighs 0.98^400 = 3e-4 against the new data
    assert rls.theta == pytest.approx([2.0, -1.0], abs=4.0 * 0.98 ** 400 * 10)


def test_rls_caps_the_covariance_of_an_unexcited_direction():
    rls = Rls([0.0, 0.0], [1e4, 1e4], forgetting=0.9, p_max=[1e4, 1e4])
    for _ in range(200):                       # only the first parameter is ever excited
        rls.update([1.0, 0.0], 5.0)
    assert rls.P[1, 1] <= 1e4 * (1 + 1e-12)
    assert np.all(np.linalg.eigvalsh(rls.P) > 0)
    assert rls.theta[0] == pytest.approx(5.0)


def test_rls_refuses_a_bad_forgetting_factor():
    with pytest.raises(ValueError, match="0 < lambda <= 1"):
        Rls([0.0], [1.0], forgetting=1.5)


def _tracker(cfg):
    return PayloadTracker(cfg["machine"], true_parameters(cfg["machine"]), cfg["controller"]["period_s"],
                          cfg["identification"]["recursive"], cfg["identification"]["pressure_full_scale_pa"])


@pytest.mark.parametrize("bad", [float("nan"), 70e6, -1e5])
def test_tracker_refuses_and_counts_a_bad_reading(base_cfg, bad):
    tr = _tracker(base_cfg)
    q, rate = (0.3, -1.2, -1.0), (0.0, 0.0, 0.0)
    good = (8e6, 1e6, 3e6, 6e6, 2e6, 1e6)
    assert tr.update(q, rate, good)
    assert not tr.update(q, rate, (8e6, 1e6, bad, 6e6, 2e6, 1e6))
    assert tr.rejected == 1
    assert tr.lp.s1 is None                    # the filters restart after a gap


def test_tracker_accepts_a_chamber_at_tank_pressure(base_cfg):
    """In motion the low side of a cylinder reads 0 Pa gauge: a reading, not a dead sensor."""
    tr = _tracker(base_cfg)
    assert tr.update((0.3, -1.2, -1.0), (0.0, 0.1, 0.0), (8e6, 1e6, 0.0, 6e6, 2e6, 1e6))
    assert tr.rejected == 0


def test_tracker_stays_at_the_prior_until_its_filter_is_warm(base_cfg):
    tr = _tracker(base_cfg)
    before = tr.groups()
    for _ in range(int(base_cfg["identification"]["recursive"]["warmup_s"] / base_cfg["controller"]["period_s"])):
        tr.update((0.3, -1.2, -1.0), (0.0, 0.0, 0.0), (9e6, 1e6, 3e6, 6e6, 2e6, 1e6))
    assert tr.used == 0
    assert tr.groups() == before
    assert tr.payload()["mass_kg"] == 0.0 and tr.payload()["com_m"] is None


def test_slow_motion_stays_inside_the_strokes_and_starts_and_ends_at_rest(base_cfg):
    m = slow_motion(base_cfg)
    dt = 1e-3
    for t in (0.0, m.duration_s):
        a, b = m.joints(t), m.joints(t + dt if t == 0.0 else t - dt)
        assert max(abs(x - y) for x, y in zip(a, b)) / dt < 1e-3     # rad/s: at rest
    assert m.joints(0.0) == pytest.approx(m.q0)


def test_slow_motion_beyond_a_stroke_is_refused_by_name(base_cfg):
    geo = FrontGeometry.from_config(base_cfg["machine"])
    q0 = slow_motion(base_cfg).q0
    with pytest.raises(ValueError, match="arm cylinder .* of its stroke"):
        SlowWaves(geo, q0, (0.0, 0.0, 0.0), (0.0, 0.6, 0.0), (10.0, 10.0, 10.0), 0.0, 2.0, 20.0)


def test_converged_at_needs_the_estimate_to_stay_inside():
    truth = {n: 100.0 for n in NAMES}

    def g(v):
        return {n: v for n in NAMES}
    hist = [(0.0, g(50.0), 0), (1.0, g(99.0), 0), (2.0, g(90.0), 0), (3.0, g(101.0), 0), (4.0, g(102.9), 0)]
    assert converged_at(hist, truth, 0.03) == 3.0
    assert converged_at(hist, truth, 0.03, until_s=1.5) == 1.0
    assert converged_at(hist + [(5.0, g(110.0), 0)], truth, 0.03) is None


def test_payload_truth_is_the_difference_of_first_moments(base_cfg):
    """payload_1500kg: 1500 kg centred at [0.80, 0.35] m in the bucket (its comment), folded
    into the bucket's mass and centre; the difference gets the block back."""
    t = payload_truth(base_cfg, base_cfg["plant_variants"]["payload_1500kg"])
    assert t["mass_kg"] == pytest.approx(1500.0)
    assert t["com_m"] == pytest.approx([0.80, 0.35], abs=2e-4)
    assert math.isclose(payload_truth(base_cfg, {})["mass_kg"], 0.0)


def test_the_task_selects_what_the_controller_flies(base_cfg):
    from firmware_py.excavator import ExcavatorController
    from firmware_py.trajectory.poses import PoseSequence
    from firmware_py.trajectory.straight_line import StraightLine
    from rig.cells import with_overrides
    for task, kind in (("line", StraightLine), ("identification_poses", PoseSequence), ("slow_motion", SlowWaves)):
        app = ExcavatorController(with_overrides(base_cfg, {"trajectory.task": task}))
        assert isinstance(app.line, kind), task


def test_a_bad_task_or_plant_change_is_refused_by_name(base_cfg):
    from drivers.can.bus import MemoryBus
    from drivers.can.codec import Codec
    from drivers.errors import ConfigError
    from rig.cells import DBC, with_overrides
    from sim_hil.excavator_sim import ExcavatorSim
    with pytest.raises(ConfigError, match="trajectory.task"):
        with_overrides(base_cfg, {"trajectory.task": "dig_a_hole"})
    cfg = with_overrides(base_cfg, {"simulation.plant_change_variant": "elephant_in_bucket"})
    a, _ = MemoryBus.pair(lambda: 0)
    with pytest.raises(ConfigError, match="simulation.plant_change_variant.*payload_1500kg"):
        ExcavatorSim(cfg, a, Codec(DBC))


def test_online_tracking_needs_the_empty_machines_groups(base_cfg):
    from drivers.can.bus import MemoryBus
    from drivers.can.codec import Codec
    from drivers.errors import ConfigError
    from firmware_py.core import ControllerCore
    from rig.cells import DBC, with_overrides
    cfg = with_overrides(base_cfg, {"identification.recursive.online": True})
    _, b = MemoryBus.pair(lambda: 0)
    with pytest.raises(ConfigError, match="identification.recursive.online.*gravity_groups"):
        ControllerCore(cfg, b, Codec(DBC))
    groups = true_parameters(base_cfg["machine"])
    core = ControllerCore(with_overrides(cfg, {"controller.load_ff.gravity_groups": groups}), b, Codec(DBC))
    assert core.tracker is not None and core.tracker.groups() == pytest.approx(groups)


def test_a_memory_that_would_shrink_is_refused_by_name(base_cfg):
    rc = dict(base_cfg["identification"]["recursive"], memory_max_s=base_cfg["identification"]["recursive"]["memory_s"] / 2)
    with pytest.raises(IdentificationError, match="memory_max_s.*allowed memory_s"):
        PayloadTracker(base_cfg["machine"], true_parameters(base_cfg["machine"]), base_cfg["controller"]["period_s"], rc)
