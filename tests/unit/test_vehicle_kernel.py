"""The virtual vehicles' compiled period (sim_hil/multicopter/vehicle_kernel.py) against the plain
Python it twins (Px4Link.control, the gust step, quad.fly): whole lockstep flights, both ways,
must give the same bytes to the controller and the same states to the last bit — through takeoff
on position setpoints, the attitude stream, an arm swinging, an offboard loss with its failsafe
(hold, then land and disarm) and a gain changed by PARAM_SET mid-flight."""
import copy

import numpy as np
import pytest

from drivers import aerial_config
from rig.aerial import run
from sim_hil.multicopter import px4_control
from sim_hil.multicopter import vehicle_kernel as vk
from sim_hil.multicopter.sim import MulticopterSim
from tests.conftest import ROOT


@pytest.fixture(scope="module")
def cfg():
    return aerial_config.load(ROOT / "config" / "aerial.yaml")


def _variant(cfg, swing=False, faults=(), **px4):
    c = copy.deepcopy(cfg)
    c["airframe"]["arm"]["swing"] = swing
    c["faults"] = list(faults)
    c["simulation"]["px4_params"].update(px4)
    return aerial_config.load_dict(c)


def _state(sim):
    return [(v.state.p, v.state.v, list(v.state.q), v.state.w, v.state.motors, v.io[:vk.IO_CMD].tolist(), v.link.mode_name,
             v.link.armed, v.link.events, v.link.pos_ctl.vel_int, v.nav.p, v.nav.v) for v in sim.vehicles]


CASES = {
    "ntsm": dict(law="ntsm", dcc=True, over={}),
    "pid-swing": dict(law="pid", dcc=False, over=dict(swing=True)),
    # vehicle 2's setpoints stop arriving at 12 s: failsafe after COM_OF_LOSS_T, then LAND, disarm
    "loss-land": dict(law="ntsm", dcc=True, over=dict(
        faults=[{"kind": "inbound_drop", "vehicle": 1, "at_s": 12.0, "duration_s": 30.0}], COM_OBL_RC_ACT=4)),
}


@pytest.mark.parametrize("case", CASES)
def test_compiled_vehicles_fly_the_python_twins_flight_to_the_bit(cfg, case):
    c = CASES[case]
    sim_cfg = _variant(cfg, **c["over"])
    runs = [run(sim_cfg, sim_cfg["controller"], c["law"], c["dcc"], duration_s=8.0, compiled_sim=comp)
            for comp in (False, True)]
    py, jit = runs
    assert not py["sim"].compiled and jit["sim"].compiled
    assert py["rows"] == jit["rows"] and len(jit["rows"]) > 300
    assert _state(py["sim"]) == _state(jit["sim"])
    if case == "loss-land":        # the failsafe path really ran, and the vehicle came down
        v = jit["sim"].vehicles[1]
        texts = [e[1] for e in v.link.events]
        assert v.link.failsafe_log and "mode LAND" in texts and "landed and disarmed" in texts, texts


def test_a_gain_set_mid_flight_reaches_the_compiled_period(cfg):
    """PARAM_SET replaces the link's gains; the next period rebuilds the kernel's constants from
    them (and flies like the Python twin with the same change)."""
    sims = [MulticopterSim(cfg, signing_timestamp=0, compiled=comp) for comp in (False, True)]
    for s in sims:
        s.tick()
        v = s.vehicles[0]
        v.link.params["MC_ROLL_P"] = 9.0       # what handle(PARAM_SET) does
        v.link.gains = px4_control.Gains(v.link.params)
        s.tick()
    v = sims[1].vehicles[0]
    assert v.consts_gains is v.link.gains and v.consts[vk.K_ATT] == 9.0
    assert _state(sims[0]) == _state(sims[1])


def test_param_set_over_mavlink_changes_the_gains(cfg):
    from pymavlink.dialects.v20 import common as mav
    sim = MulticopterSim(cfg, signing_timestamp=0)
    link = sim.vehicles[0].link
    before = link.gains
    m = mav.MAVLink_param_set_message(1, 1, b"MC_ROLL_P", 9.5, mav.MAV_PARAM_TYPE_REAL32)
    link.handle(m, 0.0, sim.vehicles[0].state)
    assert link.gains is not before and link.gains.att[0] == pytest.approx(9.5)
    sim.tick()
    assert sim.vehicles[0].consts[vk.K_ATT] == pytest.approx(9.5)
    assert np.all(np.isfinite(sim.vehicles[0].consts))
