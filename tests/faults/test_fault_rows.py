"""One test per fault row of ../shared/reference/reliability.md that concerns the bus and the
plant, injected by the simulator's scenario (sim_hil/faults.py) in lockstep, with the reaction
and its deadline read from what the controller sent cycle by cycle (the same records its MCAP
/ctrl/command channel holds) and from the simulated valve driver."""
import pytest

from firmware_py.core import ControllerCore
from firmware_py.excavator import (DONE, F_MASQUERADE, F_SENSOR_TIMEOUT, F_STUCK, F_VALVE_DRIVER, FAULT)
from rig.cells import DBC, with_overrides
from sim_hil.lockstep import run_lockstep

T = 0.010
T_FAULT = 3.0            # mid-line: the valves are open
# the valve driver (config/excavator.yaml): its own command timeout, its status period, and how
# long the controller waits for a status before it counts the driver lost
DRIVER_TIMEOUT_S, DRIVER_STATUS_S, STATUS_LIMIT_S = 0.100, 0.100, 0.35


def run(cfg, faults, max_s=9.0):
    cfg = with_overrides(cfg, {"faults": faults})
    rows = []

    class Recording(ControllerCore):
        def cycle(self, overrun=False):
            out = super().cycle(overrun)
            rows.append((clock(), self.app.state, list(self.last[1].currents_ma), self.app.fault_bits))
            return out

    holder = {}

    def make(bus, codec):
        holder["bus"] = bus
        return Recording(cfg, bus, codec)

    def clock():
        return holder["bus"]._clock_ns() / 1e9

    res = run_lockstep(cfg, str(DBC), make, max_s=max_s, stop_after_finished_s=0.3)
    return res, rows


def first_safe(rows, t0):
    """Time of the first command at or after t0 with every current at 0 mA in FAULT."""
    return next((t for t, st, cur, _ in rows if t >= t0 and st == FAULT and all(c == 0.0 for c in cur)), None)


ROWS = [  # (row, kind, message, fault bit, deadline after the fault starts)
    ("1 frame missing", "drop", "ANG_BOOM", F_SENSOR_TIMEOUT, 4 * T + T),
    # the first frame with the frozen counter is indistinguishable from a good one: 4T after the second
    ("2 counter frozen", "freeze_counter", "ANG_ARM", F_SENSOR_TIMEOUT, 5 * T + T),
    ("2 counter jumping", "jump_counter", "ANG_BUCKET", F_SENSOR_TIMEOUT, 4 * T + T),
    ("3 bad CRC", "bad_crc", "ANG_BUCKET", F_SENSOR_TIMEOUT, 4 * T + T),
    ("5 wrong DLC", "wrong_length", "PRESS_1", F_SENSOR_TIMEOUT, 4 * T + T),
    ("6 our id from another sender", "masquerade", None, F_MASQUERADE, 1 * T + T),
    ("7 implausible value", "implausible", "ANG_BOOM", F_SENSOR_TIMEOUT, 4 * T + T),
    ("8 stuck sensor", "stuck", "ANG_ARM", F_STUCK, 0.2 + 2 * T),
    ("10 bus down", "bus_down", None, F_SENSOR_TIMEOUT, 4 * T + T),
    # the driver times out on its own; its next status (at most one period later) says so, and the
    # controller's next cycle is safe and FAULT, not running on against coils at 0 mA
    ("10 deaf valve driver", "deaf_driver", None, F_VALVE_DRIVER, DRIVER_TIMEOUT_S + DRIVER_STATUS_S + 2 * T),
    # the driver's status goes silent: at worst the fault starts just after a status frame
    ("10 valve driver status missing", "drop", "VALVE_FB_2", F_VALVE_DRIVER, STATUS_LIMIT_S + 2 * T),
]


@pytest.mark.parametrize("row, kind, message, bit, deadline", ROWS, ids=[r[0] for r in ROWS])
def test_fault_row_reaches_safe_within_its_deadline(base_cfg, row, kind, message, bit, deadline):
    res, rows = run(base_cfg, [{"kind": kind, "message": message, "at_s": T_FAULT}])
    app = res["node"].app
    t_fault = res["sim"].faults.faults[0].start_ns / 1e9
    assert app.state == FAULT and app.fault_bits & bit, (app.state, app.fault_bits, app.reason)
    t_safe = first_safe(rows, t_fault)
    assert t_safe is not None and t_safe - t_fault <= deadline + 1e-9, (row, t_safe - t_fault if t_safe else None)
    # before the fault the loop was running normally (the valves were open), after it stays safe
    assert any(st != FAULT and any(c > 0 for c in cur) for t, st, cur, _ in rows if t < t_fault)
    assert all(all(c == 0.0 for c in cur) for t, st, cur, _ in rows if t >= t_safe)
    # the simulated valve driver really is at 0 mA afterwards
    assert all(c == 0.0 for c in res["sim"].ecu.driver.coil_currents_a(res["sim"].t_ns))


def test_unknown_ids_are_counted_and_the_run_goes_on(base_cfg):
    res, rows = run(base_cfg, [{"kind": "unknown_id", "at_s": T_FAULT, "duration_s": 1.0}], max_s=14.0)
    app = res["node"].app
    assert app.state == DONE and app.fault_bits == 0
    n = res["sim"].faults.applied["unknown_id"]
    assert n > 0 and res["node"].hw.rx.rejects["unknown_id"] == n


def test_a_deaf_valve_driver_zeroes_its_coils_on_its_own(base_cfg):
    """Row 10's other half: commands stop reaching the driver; it must drop every coil within its
    own timeout, whatever the controller believes."""
    cfg = with_overrides(base_cfg, {"faults": [{"kind": "deaf_driver", "at_s": T_FAULT}]})
    from sim_hil.excavator_sim import ExcavatorSim
    from drivers.can.bus import MemoryBus
    from drivers.can.codec import Codec
    clock = {"t": 0}
    sim_end, ctrl_end = MemoryBus.pair(lambda: clock["t"])
    codec = Codec(str(DBC))
    sim = ExcavatorSim(cfg, sim_end, codec)
    node = ControllerCore(cfg, ctrl_end, codec)
    timeout_s = cfg["simulation"]["valve_driver_timeout_s"]
    next_ctrl, zero_at = 5_000_000, None
    while sim.t_ns < (T_FAULT + 1.0) * 1e9:
        sim.tick()
        clock["t"] = sim.t_ns
        while next_ctrl <= sim.t_ns:
            node.cycle()
            next_ctrl += 10_000_000
        t_s = sim.t_ns / 1e9
        cur = sim.ecu.driver.coil_currents_a(sim.t_ns)
        if t_s < T_FAULT - 0.1:
            continue
        if t_s < T_FAULT:
            assert any(c > 0 for c in cur)            # the line is under way
        elif zero_at is None and all(c == 0.0 for c in cur):
            zero_at = t_s
    assert zero_at is not None and zero_at - T_FAULT <= timeout_s + 0.004, zero_at - T_FAULT
    assert sim.ecu.driver.timeouts >= 1


def test_a_bad_scenario_is_refused_with_the_key(base_cfg):
    from drivers.errors import ConfigError
    with pytest.raises(ConfigError, match=r"faults\[0\]\.kind"):
        run(base_cfg, [{"kind": "gremlins", "at_s": 1.0}])
    with pytest.raises(ConfigError, match=r"faults\[0\]\.message"):
        run(base_cfg, [{"kind": "drop", "at_s": 1.0}])


def test_the_driver_rows_deadlines_are_the_configurations(base_cfg):
    # DRIVER_TIMEOUT_S and friends restate config/excavator.yaml; a change there must reach them
    assert (base_cfg["simulation"]["valve_driver_timeout_s"], base_cfg["simulation"]["feedback_period_s"],
            base_cfg["controller"]["valve_fb_timeout_s"]) == (DRIVER_TIMEOUT_S, DRIVER_STATUS_S, STATUS_LIMIT_S)
