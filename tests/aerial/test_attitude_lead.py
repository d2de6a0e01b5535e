"""The attitude lead (`controller.attitude_lead_s`, beyond the paper): its arithmetic, the offboard
client reading MC_ROLL_P / MC_PITCH_P from the vehicle (PARAM_REQUEST_READ, real MAVLink bytes
in lockstep against the virtual vehicles), what it refuses, and what it buys on PX4's default
attitude gain."""
import copy
import math

import pytest
from pymavlink.dialects.v20 import common as mav

from drivers import aerial_config
from drivers.errors import ConfigError
from drivers.mavlink_signing import link as signed_link
from firmware_py.aerial.app import AerialApp
from firmware_py.aerial.offboard import FAULT, STREAM, OffboardClient
from rig.aerial import metrics, run
from tests.conftest import ROOT

AXES = ("Xe1", "Xe2", "Ye1", "Ye2")


@pytest.fixture(scope="module")
def cfg():
    return aerial_config.load(ROOT / "config" / "aerial.yaml")


def with_(cfg, lead, px4_params):
    c = copy.deepcopy(cfg)
    c["controller"]["attitude_lead_s"] = lead
    c["simulation"]["px4_params"] = dict(px4_params)
    return c


def test_the_lead_adds_lead_over_period_times_the_change_within_the_tilt_limit(cfg):
    app = AerialApp(with_(cfg, 0.1, {}))
    lim, T = math.radians(35.0), 0.02
    assert app._lead(0, 0.01, -0.02, lim, T) == (0.01, -0.02)       # no previous command: as is
    # 0.1 s / 0.02 s = 5 times the change: roll 0.02 + 5 * 0.01 = 0.07, pitch -0.03 + 5 * -0.01 = -0.08
    r, p = app._lead(0, 0.02, -0.03, lim, T)
    assert r == pytest.approx(0.07, abs=1e-12) and p == pytest.approx(-0.08, abs=1e-12)
    # a jump of 0.2 rad would lead to 1.2 rad: held at the 35 degree limit
    assert app._lead(0, 0.22, -0.03, lim, T) == (pytest.approx(lim), pytest.approx(-0.03))
    assert app._lead(1, 0.3, 0.3, lim, T) == (0.3, 0.3)              # each vehicle has its own history
    # after a missed cycle the change took 0.04 s: 0.1 / 0.04 = 2.5 times it, 0.31 + 0.025, 0.29 - 0.025
    r, p = app._lead(1, 0.31, 0.29, lim, 2 * T)
    assert r == pytest.approx(0.335, abs=1e-12) and p == pytest.approx(0.265, abs=1e-12)
    # a cycle 5 ms after that one (the release after a late wake) differentiates over 10 ms at
    # least: 0.311 + 0.1 / 0.01 * 0.001 = 0.321, not 0.311 + 0.1 / 0.005 * 0.001 = 0.331
    r, p = app._lead(1, 0.311, 0.29, lim, 0.005)
    assert r == pytest.approx(0.321, abs=1e-12) and p == pytest.approx(0.29, abs=1e-12)
    off = AerialApp(with_(cfg, 0.0, {}))
    off._lead(0, 0.01, 0.0, lim, T)
    assert off._lead(0, 0.05, 0.0, lim, T) == (0.05, 0.0)


def test_a_bad_gap_mode_is_refused_by_name(cfg):
    with pytest.raises(ValueError) as exc:
        AerialApp(cfg, after_gap="skip")
    assert "'skip'" in str(exc.value) and "cycle_times, restart, none" in str(exc.value)


@pytest.mark.parametrize("bad", ["auto", 1.5, -0.1, True])
def test_a_bad_lead_is_refused_by_name(cfg, bad):
    with pytest.raises(ConfigError) as exc:
        aerial_config.SCHEMA["controller"]["attitude_lead_s"].check("controller.attitude_lead_s", bad)
    assert "controller.attitude_lead_s" in str(exc.value) and "[0.0, 1.0]" in str(exc.value)


def test_from_vehicle_reads_each_gain_by_name_over_mavlink(cfg):
    """Roll and pitch gains set apart on the vehicles: the client asks for both, gets them, arms
    only then, and the leads are their inverses, not swapped."""
    c = with_(cfg, "from_vehicle", {"MC_ROLL_P": 8.0, "MC_PITCH_P": 6.5})
    r = run(c, c["controller"], "ntsm", True, duration_s=2.0)
    app = r["app"]
    assert [s for s, _ in r["clients"]] == ["FLYING", "FLYING"], r["clients"]
    assert app.leads() == [(pytest.approx(1 / 8.0), pytest.approx(1 / 6.5))] * 2
    assert AerialApp(c).leads() == [None, None]                   # before the vehicles answered
    assert AerialApp(with_(cfg, 0.05, {})).leads() == [(0.05, 0.05)] * 2
    for i in range(2):
        # and the offboard-loss timeout every client reads (PX4's default 1 s)
        assert app.clients[i].params == {"MC_ROLL_P": 8.0, "MC_PITCH_P": 6.5, "COM_OF_LOSS_T": 1.0}
        assert app.lead_s(i) == (pytest.approx(1 / 8.0), pytest.approx(1 / 6.5))
        states = [s for _, s, _ in app.clients[i].events]
        assert states.index("ARMING") > states.index(STREAM)


def test_a_vehicle_reporting_an_unusable_gain_is_refused_before_arming(cfg):
    c = with_(cfg, "from_vehicle", {"MC_ROLL_P": 0.0})
    r = run(c, c["controller"], "ntsm", True, duration_s=1.0)
    for state, reason in r["clients"]:
        assert state == FAULT and reason == "vehicle reports MC_ROLL_P = 0.0: expected a value in [1.0, 50.0]"
    assert not any(v.link.armed for v in r["sim"].vehicles)


def test_a_vehicle_that_never_answers_ends_in_fault_after_five_requests():
    """The client on its own, fed heartbeats and positions by a stand-in vehicle that ignores
    parameter requests: five PARAM_REQUEST_READ per name, 0.5 s apart, then FAULT, never armed."""
    c = OffboardClient(1, stale_s=0.2, params_wanted={"MC_ROLL_P": (1.0, 50.0)})
    vehicle = signed_link(1, 1, None, 0)
    parser = signed_link(245, 190, None, 0)
    sent = []
    t = 0.0
    while t < 4.0 and c.state != FAULT:
        for m in (vehicle.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, mav.MAV_STATE_STANDBY),
                  vehicle.local_position_ned_encode(int(t * 1000), 0, 0, 0, 0, 0, 0)):
            for dm in parser.parse_buffer(m.pack(vehicle)) or []:
                c.receive(dm, t)
        for m in c.step(t, c.position_setpoint((0.0, 0.0, 0.0))):
            sent.append((t, m))
        t += 0.02
    asks = [(tt, m) for tt, m in sent if m.get_type() == "PARAM_REQUEST_READ"]
    assert c.state == FAULT and c.reason == "vehicle did not report MC_ROLL_P after 5 requests"
    assert len(asks) == 5 and all(m.param_id == "MC_ROLL_P" and m.param_index == -1 for _, m in asks)
    assert all(b - a == pytest.approx(0.5, abs=0.021) for (a, _), (b, _) in zip(asks, asks[1:]))
    assert not any(m.get_type() == "COMMAND_LONG" and m.command == mav.MAV_CMD_COMPONENT_ARM_DISARM for _, m in sent)


def test_on_px4s_default_attitude_gain_the_lead_takes_ntsm_out_of_its_limit_cycle(cfg):
    """MC_ROLL_P = MC_PITCH_P = 6.5 (PX4's default, no override): without the lead Table 2's NTSM
    falls into the 0.5 Hz cycle (docs/aerial.md: IAE 870-1120 cm s); with 1/MC_ROLL_P read from the
    vehicle each axis is below a fifth of that, and below the configured gain-12 vehicles'
    NTSM without the lead."""
    def iae(c):
        r = run(c, c["controller"], "ntsm", True, duration_s=40.0)
        assert [s for s, _ in r["clients"]] == ["FLYING", "FLYING"], r["clients"]
        m = metrics(r["rows"], 2, c["controller"]["period_s"])
        return {k: m[k]["IAE"] for k in AXES}
    without = iae(with_(cfg, 0.0, {}))
    lead = iae(with_(cfg, "from_vehicle", {}))
    configured = iae(cfg)
    for k in AXES:
        assert lead[k] < 0.2 * without[k], (k, lead[k], without[k])
        assert lead[k] < configured[k], (k, lead[k], configured[k])


def test_the_experiment_command_takes_the_lead_with_set_and_refuses_a_bad_one(tmp_path):
    import json
    import os
    import subprocess
    import sys
    exe = os.path.join(os.path.dirname(sys.executable), "firmware-py")
    base = [exe, "experiment", "aerial-collaborative", "--experiments", "exp1", "--seeds", "1", "--duration", "5",
            "--json", "--out", str(tmp_path)]
    bad = subprocess.run(base + ["--set", "controller.attitude_lead_s=auto"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "controller.attitude_lead_s" in bad.stderr and "from_vehicle" in bad.stderr
    ok = subprocess.run(base + ["--set", "controller.attitude_lead_s=from_vehicle", "--set", "simulation.px4_params={}"],
                        capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0, ok.stderr
    configs = json.loads(ok.stdout)["exp1"]["configurations"]
    assert [c["label"] for c in configs] == ["TDE-PID", "NTSM"]
    assert all(c["clients"] == [["FLYING", ""], ["FLYING", ""]] for c in configs)
