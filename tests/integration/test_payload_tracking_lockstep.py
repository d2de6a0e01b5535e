"""Issue 4: the recursive estimate follows a payload change within 10 s of slow motion.

Lockstep over the in-memory bus: the static identification gives the empty machine's groups,
then the controller flies the configured slow motion.  Partway through, the simulator's plant
takes a payload into the bucket (the test rig's hand, not a bus message).  The tracker sees only
the bus readings.  The true groups and payload come from the configurations."""
import copy

import pytest

from firmware_py.ident.gravity import NAMES, true_parameters
from rig.cells import with_overrides
from rig.identify import (collect_lockstep, converged_at, estimate, payload_truth, pose_sequence, recursive_report,
                          track_payload)


@pytest.fixture(scope="module")
def groups0(base_cfg):
    return estimate(base_cfg, collect_lockstep(base_cfg, pose_sequence(base_cfg))).theta


@pytest.fixture(scope="module")
def report(base_cfg, groups0):
    return recursive_report(base_cfg, base_cfg, groups0)


def test_payload_is_followed_within_ten_seconds(base_cfg, report):
    assert report["change_variant"] == "payload_1500kg"
    assert report["converged_after_change_s"] is not None
    assert report["converged_after_change_s"] <= 10.0
    assert report["samples_rejected"] == 0


def test_estimate_matches_the_loaded_plant(base_cfg, report):
    truth = true_parameters(with_overrides(base_cfg, base_cfg["plant_variants"]["payload_1500kg"])["machine"])
    for n in NAMES:
        assert report["groups"][n]["true_value"] == pytest.approx(truth[n])
        assert report["groups"][n]["rel_error"] <= 0.03, n
    pl = report["payload"]
    assert pl["mass_kg"] == pytest.approx(1500.0, rel=0.02)       # the variant's comment: 1.5 t of gravel
    assert pl["com_m"] == pytest.approx([0.80, 0.35], abs=0.03)   # centred at [0.80, 0.35] m


def test_empty_machine_is_held_before_the_change(report):
    """Before the bucket is loaded the tracker must not invent a payload."""
    before = [r for r in report["timeline"] if 6.0 <= r["t_s"] < report["changed_at_s"]]
    assert before
    assert max(abs(r["mass_kg"]) for r in before) < 30.0
    assert report["before_change_worst_rel_error"] <= 0.03


def test_friction_comes_out_near_the_plant_law(base_cfg, report):
    """The seals' Coulomb friction is identified along the way (plant: 3000 / 3000 / 2000 N)."""
    for j, f in report["friction"].items():
        assert f["coulomb_n"] == pytest.approx(base_cfg["friction"]["coulomb_n"][j], rel=0.5), j


def test_dumping_the_payload_is_followed_too(base_cfg, groups0):
    """The other direction: the plant starts loaded (the tracker starting from the empty
    machine) and the bucket is emptied partway.  Emptied, the bucket's own groups are small
    (P3 312, Q3 130 kg m: 3 % of Q3 is 38 N m of bucket torque, the size of the torque residual
    in motion), so they are held to 5 %; the mass and the large groups to the usual bounds."""
    loaded = with_overrides(base_cfg, base_cfg["plant_variants"]["payload_1500kg"])
    empty_bucket = {f"machine.links.bucket.{k}": copy.deepcopy(v)
                    for k, v in base_cfg["machine"]["links"]["bucket"].items() if k in ("mass_kg", "com_m", "izz_com_kg_m2")}
    assert payload_truth(loaded, empty_bucket)["mass_kg"] == pytest.approx(-1500.0)
    rc = base_cfg["identification"]["recursive"]
    run = track_payload(base_cfg, loaded, groups0, empty_bucket, rc["change_at_s"])
    t_ch, end = run["changed_at_s"], run["duration_s"]
    loaded_groups = true_parameters(loaded["machine"])
    assert converged_at(run["history"], loaded_groups, rc["tolerance"], 0.0, t_ch - 0.05) is not None
    empty = true_parameters(base_cfg["machine"])
    settled = [h for h in run["history"] if t_ch + 10.0 <= h[0] <= end]
    assert settled
    for t, groups, mass in settled:
        assert abs(mass) < 30.0, (t, mass)
        for n in ("P1", "P2"):
            assert abs(groups[n] - empty[n]) <= rc["tolerance"] * empty[n], (t, n)
        for n in ("P3", "Q3"):
            assert abs(groups[n] - empty[n]) <= 0.05 * empty[n], (t, n)


def test_without_the_covariance_reset_forgetting_alone_is_slower(base_cfg, groups0, report):
    """The change detector is what makes 10 s: with it switched off (threshold out of reach),
    forgetting alone walks the estimate there more slowly."""
    cfg = with_overrides(base_cfg, {"identification.recursive.reset_sigma": 1e6})
    slow = recursive_report(cfg, cfg, groups0)
    assert slow["covariance_resets"] == 0
    assert report["covariance_resets"] >= 1
    assert slow["converged_after_change_s"] is None or slow["converged_after_change_s"] > report["converged_after_change_s"]


def test_followed_as_the_bus_delivers_on_a_loaded_host(base_cfg, groups0):
    """Over udp_multicast on this VM about one cycle in ten finds no new frame and the next one
    two, and now and then only the boom's frame of a sample has arrived (LateDelivery reproduces
    that, seeded); the controller flies on what it got.  Still within 10 s, and the same bounds."""
    from sim_hil.lockstep import LateDelivery
    rc = base_cfg["identification"]["recursive"]
    change = base_cfg["plant_variants"][rc["change_variant"]]
    buses = []

    def late(bus):
        buses.append(LateDelivery(bus, seed=3, p_none=0.106, p_partial=0.012))
        return buses[-1]

    run = track_payload(base_cfg, base_cfg, groups0, change, rc["change_at_s"], bus_wrap=late)
    after = true_parameters(with_overrides(base_cfg, change)["machine"])
    conv = converged_at(run["history"], after, rc["tolerance"], run["changed_at_s"], run["duration_s"])
    assert conv is not None and conv - run["changed_at_s"] <= 10.0, conv
    assert run["final"]["mass_kg"] == pytest.approx(1500.0, rel=0.02)
    assert buses[0].short_drains > 250          # the delivery really was irregular (3000 cycles)


def test_the_growing_memory_settles_sooner_than_a_fixed_short_one(base_cfg, groups0, report):
    """The forgetting's memory grows from memory_s after the reset to memory_max_s; held at the
    short memory_s the settled estimate follows the residual's wander and stays out of the 3 %
    band longer (from the identified groups, seed 20021: 6.6 s against 5.1 s; docs/excavator-experiments.md)."""
    rc = base_cfg["identification"]["recursive"]
    fixed = with_overrides(base_cfg, {"identification.recursive.memory_max_s": rc["memory_s"]})
    short = recursive_report(fixed, fixed, groups0)
    assert short["converged_after_change_s"] is not None
    assert short["converged_after_change_s"] > report["converged_after_change_s"] + 0.5, \
        (short["converged_after_change_s"], report["converged_after_change_s"])
