"""The valve driver's status (VALVE_FB_1/2) in the controller: the hardware layer's view of it
(Inputs.valve_fb: cycles since each coil group's last status frame, and its bits), the READY
gate (the run starts only once both groups report armed), and RUN's reaction to a driver that
timed out, disarmed or went silent (FAULT, latched, with the group named).

The controller tests feed a fresh ExcavatorController the inputs a lockstep run really produced
(the simulator's driver, over the in-memory bus), with the status fields changed where a test
says so; everything else is what the plant sent."""
import dataclasses

import pytest

from drivers.can.bus import MemoryBus
from drivers.can.codec import Codec
from drivers.can.records import ValveFb1, ValveFb2
from drivers.errors import ConfigError
from firmware_py.core import ControllerCore
from firmware_py.excavator import (F_VALVE_DRIVER, FAULT, FB_CMD_TIMEOUT, FB_E2E_ERROR, FB_NOT_ARMED, READY, RUN,
                                   ExcavatorController)
from rig.cells import DBC, with_overrides
from sim_hil.lockstep import run_lockstep


# ---- the hardware layer ------------------------------------------------------------------
def _send_status(codec, end, counter, fb1, fb2):
    """Both status frames with (cmd_timeout, not_armed, e2e_error) per group."""
    for name, rec in (("VALVE_FB_1", ValveFb1(0.0, 0.0, 0.0, *fb1)), ("VALVE_FB_2", ValveFb2(0.0, 0.0, 0.0, *fb2))):
        fid, data, _ = codec.encode(name, rec, counter)
        end.send(fid, data)


@pytest.mark.parametrize("compiled", [False, True], ids=["reference", "compiled"])
def test_each_groups_status_and_its_age_reach_the_inputs(compiled):
    from firmware_py.hardware.excavator_can import ExcavatorCanHardware
    codec = Codec(DBC)
    sim_end, ctrl_end = MemoryBus.pair(lambda: 0)
    hw = ExcavatorCanHardware(ctrl_end, codec, compiled=compiled)
    assert hw.read()[0].valve_fb == [[None, 0], [None, 0]]          # nothing heard yet
    _send_status(codec, sim_end, 0, (0, 1, 0), (1, 1, 1))
    assert hw.read()[0].valve_fb == [[0, FB_NOT_ARMED], [0, FB_CMD_TIMEOUT | FB_NOT_ARMED | FB_E2E_ERROR]]
    hw.read()
    assert hw.read()[0].valve_fb == [[2, FB_NOT_ARMED], [2, 7]]      # the newest bits, two cycles old
    fid, data, _ = codec.encode("VALVE_FB_1", ValveFb1(0.0, 0.0, 0.0, 0, 0, 0), 1)
    sim_end.send(fid, data)
    assert hw.read()[0].valve_fb == [[0, 0], [3, 7]]                 # group 1 armed now, group 2 unheard
    bad = bytearray(codec.encode("VALVE_FB_2", ValveFb2(0.0, 0.0, 0.0, 0, 0, 0), 1)[1])
    bad[-1] ^= 0xFF                                                   # a corrupted status is not a status
    sim_end.send(codec.frame_id("VALVE_FB_2"), bytes(bad))
    assert hw.read()[0].valve_fb == [[1, 0], [4, 7]] and hw.rx.rejected == 1


# ---- the controller ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def recorded(base_cfg):
    """The inputs of the first 3 s of a clean lockstep run (the run starts at about 0.5 s)."""
    inputs, states = [], []

    class Recording(ControllerCore):
        def cycle(self, overrun=False):
            out = super().cycle(overrun)
            inputs.append(self.last[0])
            states.append(self.app.state)
            return out
    run_lockstep(base_cfg, str(DBC), lambda bus, codec: Recording(base_cfg, bus, codec), max_s=3.0)
    return inputs, states


def _feed(cfg, inputs, tamper=lambda k, fb: fb):
    """A fresh controller on the recorded inputs; tamper(cycle, valve_fb) -> the valve_fb it sees.
    Returns the controller and its outputs."""
    app = ExcavatorController(cfg)
    outs = []
    for k, inp in enumerate(inputs, start=1):
        fb = tamper(k, [list(g) for g in inp.valve_fb]) if inp.valve_fb is not None else None
        outs.append(app.step(dataclasses.replace(inp, valve_fb=fb)))
        if app.state == FAULT:
            break
    return app, outs


def _first(states, state):
    return next(k for k, s in enumerate(states, start=1) if s == state)


def test_the_recorded_driver_is_armed_before_the_hold_ends_so_the_run_starts_as_before(base_cfg, recorded):
    inputs, states = recorded
    ready, run = _first(states, READY), _first(states, RUN)
    hold = round(base_cfg["controller"]["ready_hold_s"] / base_cfg["controller"]["period_s"])
    assert run - ready == hold
    # the status said armed, fresh, before the hold ended; and without any driver feedback (an
    # older recording) the controller does exactly what it did with it
    assert any(inp.valve_fb == [[0, 0], [0, 0]] for inp in inputs[ready:run])
    app_fb, with_fb = _feed(base_cfg, inputs)
    app_none, without = _feed(base_cfg, inputs, lambda k, fb: None)
    assert app_fb.state == app_none.state == RUN and app_fb.fault_bits == 0
    assert [o.currents_ma for o in with_fb] == [o.currents_ma for o in without]


def test_a_driver_that_never_arms_holds_the_start_then_faults(base_cfg, recorded):
    inputs, states = recorded
    c = base_cfg["controller"]
    hold = round(c["ready_hold_s"] / c["period_s"])
    wait = round(c["valve_arm_timeout_s"] / c["period_s"])

    def group2_not_armed(k, fb):
        fb[1][1] |= FB_NOT_ARMED
        return fb
    ready = _first(states, READY)
    assert len(inputs) > ready + hold + wait + 10
    # (the recorded plant moves after its own run started; a controller in READY does not look)
    app, outs = _feed(base_cfg, inputs, group2_not_armed)
    assert app.state == FAULT and app.fault_bits == F_VALVE_DRIVER
    assert "valve driver group 2 not armed" in app.reason and "not_armed" in app.reason, app.reason
    fault_k = app.transitions[-1][0]
    assert fault_k - ready == hold + wait
    # until then it held the valves in neutral, energised (what arms a driver), and never ran
    assert all(o.state == READY and o.energise and not any(o.currents_ma) for o in outs[ready:fault_k - 1])
    assert outs[-1].state == FAULT and not outs[-1].energise and not any(outs[-1].currents_ma)


def test_a_late_arming_starts_the_run_on_the_first_cycle_both_groups_are_armed(base_cfg, recorded):
    inputs, states = recorded
    run = _first(states, RUN)
    late = run + 7           # group 1's status says not armed until then, armed from its next frame on
    fresh_after = next(k for k in range(late + 1, len(inputs) + 1) if inputs[k - 1].valve_fb[0][0] == 0)

    def arm_late(k, fb):
        if k <= late:
            fb[0][1] |= FB_NOT_ARMED
        return fb
    app, outs = _feed(base_cfg, inputs[:fresh_after + 5], arm_late)
    assert app.state == RUN and app.fault_bits == 0
    assert next(k for k, o in enumerate(outs, start=1) if o.state == RUN) == fresh_after


@pytest.mark.parametrize("bit, text", [(FB_CMD_TIMEOUT, "reports a command timeout (VALVE_FB_2.cmd_timeout)"),
                                       (FB_NOT_ARMED, "reports not armed (VALVE_FB_2.not_armed) in RUN")],
                         ids=["cmd_timeout", "not_armed"])
def test_a_driver_that_drops_out_in_run_faults_on_the_cycle_its_status_arrives(base_cfg, recorded, bit, text):
    inputs, states = recorded
    run = _first(states, RUN)
    at = next(k for k in range(run + 100, len(inputs) + 1) if inputs[k - 1].valve_fb[1][0] == 0)

    def drop_out(k, fb):
        if k >= at and fb[1][0] == 0:
            fb[1][1] |= bit
        return fb
    app, outs = _feed(base_cfg, inputs, drop_out)
    assert app.state == FAULT and app.fault_bits == F_VALVE_DRIVER and text in app.reason, app.reason
    assert len(outs) == at and app.transitions[-1][0] == at
    assert any(outs[at - 2].currents_ma) and not any(outs[-1].currents_ma) and not outs[-1].energise


def test_a_rejected_command_reported_by_the_driver_does_not_stop_the_run(base_cfg, recorded):
    inputs, _ = recorded

    def e2e(k, fb):
        fb[0][1] |= FB_E2E_ERROR
        fb[1][1] |= FB_E2E_ERROR
        return fb
    app, outs = _feed(base_cfg, inputs, e2e)
    _, clean = _feed(base_cfg, inputs)
    assert app.state == RUN and [o.currents_ma for o in outs] == [o.currents_ma for o in clean]


def test_a_silent_status_faults_after_its_limit(base_cfg, recorded):
    inputs, states = recorded
    run = _first(states, RUN)
    limit = round(base_cfg["controller"]["valve_fb_timeout_s"] / base_cfg["controller"]["period_s"])
    last_heard = next(k for k in range(run + 50, len(inputs) + 1) if inputs[k - 1].valve_fb[0][0] == 0)

    def silent(k, fb):              # group 1's frames stop after last_heard: its age keeps growing
        if k > last_heard:
            fb[0][0] = k - last_heard
        return fb
    app, outs = _feed(base_cfg, inputs, silent)
    assert app.state == FAULT and app.fault_bits == F_VALVE_DRIVER
    assert f"VALVE_FB_1 (valve driver group 1) missing for {limit + 1} cycles (limit {limit})" == app.reason
    assert app.transitions[-1][0] == last_heard + limit + 1


def test_a_status_limit_within_the_status_period_is_refused(base_cfg):
    from drivers import excavator_config
    with pytest.raises(ConfigError, match=r"controller\.valve_fb_timeout_s.*feedback_period_s"):
        excavator_config.check(with_overrides(base_cfg, {"controller.valve_fb_timeout_s": 0.1}))
    with pytest.raises(ConfigError, match=r"controller\.valve_arm_timeout_s"):
        excavator_config.check(with_overrides(base_cfg, {"controller.valve_arm_timeout_s": -1.0}))
