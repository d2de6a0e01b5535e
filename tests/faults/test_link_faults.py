"""MAVLink-side fault rows (reliability table rows 16-19) injected by the virtual vehicles
(sim_hil/multicopter/faults.py) into a lockstep flight of the collaborative controller, each
reaction and its deadline read from the clients' and the vehicles' own records."""
import copy
import math

import pytest

from drivers import aerial_config
from drivers.errors import ConfigError
from rig.aerial import run
from tests.aerial.conftest import ROOT

T_FAULT = 11.0                  # s of simulated time: the vehicles are flying the trajectory by then


@pytest.fixture(scope="module")
def cfg():
    return aerial_config.load(f"{ROOT}/config/aerial.yaml")


def _fly(cfg, faults, duration_s=6.0):
    c = copy.deepcopy(cfg)
    c["faults"] = faults
    c = aerial_config.load_dict(c)
    return run(c, c["controller"], "ntsm", True, duration_s=duration_s)


def _events(client):
    return [(t, s, why) for t, s, why in client.events]


def test_stale_telemetry_stops_the_stream_and_asks_for_hold(cfg):
    """Row 17: vehicle 1 stops sending; its client FAULTs within telemetry_stale_s + one period
    and asks for Hold, which the vehicle (still listening) obeys; vehicle 2 flies on."""
    r = _fly(cfg, [{"kind": "telemetry_drop", "vehicle": 0, "at_s": T_FAULT, "duration_s": 2.0}])
    sim = r["sim"]
    c1 = [e for e in r["clients"]]
    assert c1[0][0] == "FAULT" and "stale" in c1[0][1] and c1[1] == ("FLYING", "")
    stale_s, period = cfg["controller"]["telemetry_stale_s"], cfg["controller"]["period_s"]
    v1 = sim.vehicles[0].link
    # the vehicle's own record of the Hold request and when the client's last setpoint came
    hold = [(t, text) for t, text in v1.events if "HOLD" in text.upper()]
    assert hold, v1.events[-5:]
    assert T_FAULT < hold[0][0] <= T_FAULT + stale_s + 2 * period + sim.period_s, (hold[0], stale_s)
    assert v1.mode_name != "OFFBOARD"


def test_a_paused_setpoint_stream_triggers_the_vehicles_failsafe(cfg):
    """Row 16: nothing from the client reaches vehicle 2; PX4's COM_OF_LOSS_T later it leaves
    OFFBOARD on its own (COM_OBL_RC_ACT), and the client notices the mode change."""
    r = _fly(cfg, [{"kind": "inbound_drop", "vehicle": 1, "at_s": T_FAULT, "duration_s": 3.0}])
    link = r["sim"].vehicles[1].link
    loss_t = link.params["COM_OF_LOSS_T"]
    fs = link.failsafe_log
    assert len(fs) == 1 and fs[0]["last_setpoint_t_s"] < T_FAULT + 0.03
    assert loss_t <= fs[0]["t_s"] - fs[0]["last_setpoint_t_s"] <= loss_t + 0.05, fs
    assert r["clients"][1][0] == "FAULT" and "OFFBOARD" in r["clients"][1][1]
    assert r["clients"][0] == ("FLYING", "")


def test_frames_lost_on_the_way_to_a_vehicle_are_counted_from_their_numbers(cfg):
    """Half a second of vehicle 2's inbound link lost (short of the failsafe): the vehicle counts
    the missing frames from the controller's numbering, as PX4's receiver does, exactly the
    datagrams the fault dropped; nothing is missing elsewhere."""
    r = _fly(cfg, [{"kind": "inbound_drop", "vehicle": 1, "at_s": T_FAULT, "duration_s": 0.5}])
    lost = [v.link.counters["seq_lost"] for v in r["sim"].vehicles]
    assert r["sim"].faults.applied["inbound_drop"] >= 20 and lost == [0, r["sim"].faults.applied["inbound_drop"]], lost
    assert r["app"].rx_seq_lost == [0, 0] and r["clients"] == [("FLYING", ""), ("FLYING", "")]


def test_a_stall_of_the_controller_itself_does_not_kick_the_vehicles(cfg):
    """The controller's process is stopped for 0.5 s in flight (a VM stall, swapping; short of the
    vehicles' 1 s offboard-loss failsafe) and then reads what queued up.  Its delayed samples are
    then 0.5 s old, not L: until 2026-12-16 the second difference of Eq. 15 divided 0.5 s of motion
    by L^2, an estimate of some 300 m/s^2, and the vehicles tilted to 42-48 deg (77 deg over the
    real processes) and strayed a metre (2.7 m).  Now the second difference takes the cycles' real
    spacing: the tilt stays within 5 deg of an undisturbed flight's and the error under half a metre."""
    import math as _m
    calm = run(cfg, cfg["controller"], "ntsm", True, duration_s=8.0, stall=(T_FAULT, 0.0))
    r = run(cfg, cfg["controller"], "ntsm", True, duration_s=8.0, stall=(T_FAULT, 0.5))
    gaps = r["app"].loop_gaps
    assert gaps["count"] == 1 and 0.5 <= gaps["max_s"] <= 0.5 + 2 * cfg["controller"]["period_s"], gaps
    assert calm["app"].loop_gaps["count"] == 0
    assert r["clients"] == [("FLYING", ""), ("FLYING", "")]
    assert max(r["tilt_max_deg"]) <= max(calm["tilt_max_deg"]) + 5.0, (r["tilt_max_deg"], calm["tilt_max_deg"])
    t0 = r["app"].t_exp0
    err = [max(_m.hypot(x["p"][i][0] - x["p_d"][i][0], x["p"][i][1] - x["p_d"][i][1]) for i in range(2))
           for x in r["rows"] if T_FAULT - t0 <= x["t_s"] <= T_FAULT - t0 + 3.0]
    assert err and max(err) < 0.5, max(err)


@pytest.mark.parametrize("at_s,stall_s,machine", [(14.0, 0.02, False), (15.0, 0.071, True)],
                         ids=["one missed cycle", "machine stall 71 ms"])
def test_a_short_stall_leaves_the_flight_where_it_was(cfg, at_s, stall_s, machine):
    """Short stalls while the TDE-PID (the law most sensitive to them: its slow pole is 3.7 s)
    flies the circle: the vehicles must stay within 3 cm of the undisturbed flight over the next
    10 s.  One missed cycle: the controller alone stopped for 20 ms (a VM hiccup).  A machine
    stall: everything stopped for 71 ms; the controller wakes first and runs a cycle on samples
    71 ms old, and the next 9 ms later, once the vehicles' side caught up (what a CI run showed
    over the real processes).

    The force sums the estimates (f(t) = ... + f(t-L) - mbar p''(t-L)), so each noisy second
    difference must be used exactly once.  Until 2026-12-17 the estimates restarted after a gap
    and the last one was used twice more: 5-9 cm off after one missed cycle, 36-62 cm after a
    machine stall, and a HIL run in CI 13 % over its lockstep twin.  Taking the cycles' spacing
    without holding the disturbance (9e5b8bb) fixed the first (1.2 cm) but not the second: the
    9 ms spacing turned the stale samples' extrapolation error into kicks (9 cm here, 57 cm at
    22 s).  Now a cycle without a usable sample holds the disturbance estimate: 0.7 / 1.5 cm."""
    import math as _m
    calm = run(cfg, cfg["controller"], "pid", False, duration_s=18.0)
    r = run(cfg, cfg["controller"], "pid", False, duration_s=18.0, stall=(at_s, stall_s), machine_stall=machine)
    assert r["app"].loop_gaps["count"] == 1 and r["app"].loop_gaps["max_s"] >= stall_s, r["app"].loop_gaps
    t0, ref = r["app"].t_exp0, {round(x["t_s"], 6): x for x in calm["rows"]}
    dev = [max(_m.hypot(x["p"][i][0] - y["p"][i][0], x["p"][i][1] - y["p"][i][1]) for i in range(2))
           for x in r["rows"] if at_s - t0 <= x["t_s"] <= at_s - t0 + 10.0
           for y in [ref.get(round(x["t_s"], 6))] if y is not None]
    assert len(dev) > 450 and max(dev) < 0.03, (len(dev), max(dev, default=None))


def test_garbage_on_the_link_is_survived(cfg):
    """Row 18: random bursts of up to 280 bytes beside every telemetry datagram for 2 s: both
    clients fly on, the tracking stays what it was."""
    clean = _fly(cfg, [])
    r = _fly(cfg, [{"kind": "garbage", "vehicle": 0, "at_s": T_FAULT, "duration_s": 2.0}])
    assert r["sim"].faults.applied["garbage"] >= 300
    assert r["clients"] == [("FLYING", ""), ("FLYING", "")]
    # the garbage cost no real frame: none is missing from the vehicle's numbering (until
    # 2026-12-16 a partial frame at a garbage datagram's end swallowed the next datagram: 279 lost)
    assert r["app"].rx_seq_lost == [0, 0] and r["app"].rx_seq[0].received > 500, r["app"].rx_seq_lost
    assert r["app"].rx_dropped[0]["bad_data"] >= r["sim"].faults.applied["garbage"] // 2
    worst = lambda res: max(abs(x["p_d"][0][k] - x["p"][0][k]) for x in res["rows"] for k in range(2))  # noqa: E731
    assert worst(r) <= 1.5 * worst(clean) + 0.02, (worst(r), worst(clean))


def test_nan_telemetry_is_rejected_before_the_law(cfg):
    """Row 19: LOCAL_POSITION_NED with NaN position and a valid CRC.  The client counts and
    drops it; no NaN reaches the law or a setpoint (the vehicle counts NaN commands)."""
    r = _fly(cfg, [{"kind": "nan_position", "vehicle": 0, "at_s": T_FAULT, "duration_s": 0.1}])
    sim = r["sim"]
    sent = sim.faults.applied["nan_position"]
    assert sent >= 5
    assert r["app"].clients[0].rejected_nonfinite == sent
    assert r["clients"] == [("FLYING", ""), ("FLYING", "")]
    assert all(math.isfinite(x["p"][0][k]) for x in r["rows"] for k in range(3))
    assert sim.vehicles[0].link.counters["nan"] == 0


@pytest.mark.parametrize("bad, key", [({"kind": "jam", "vehicle": 0}, "faults[0].kind"),
                                      ({"kind": "garbage", "vehicle": 5}, "faults[0].vehicle"),
                                      ({"kind": "telemetry_drop", "message": "NOPE"}, "faults[0].message"),
                                      ({"kind": "garbage", "at_s": -1}, "faults[0].at_s"),
                                      ({"kind": "garbage", "when": 3}, "faults[0].when")])
def test_a_bad_link_fault_is_refused_with_its_key(cfg, bad, key):
    c = copy.deepcopy(cfg)
    c["faults"] = [bad]
    with pytest.raises(ConfigError) as e:
        aerial_config.load_dict(c)
    assert key in str(e.value)


@pytest.mark.system
def test_stale_telemetry_over_real_processes_read_back_from_the_mcap_files(tmp_path):
    """Row 17 once more, as two real processes on loopback UDP, the reaction and its deadline read
    from the MCAP files both leave: vehicle 1 stops sending at 12 s (simulator time); its client
    must FAULT on stale telemetry and ask for Hold, and the vehicle logs HOLD within
    telemetry_stale_s + 3 periods (+ scheduling slack) of the fault; the controller then stops (rc 3)."""
    import glob
    import json as _json
    import os

    from drivers.mcap_read import read_mcap
    from rig.aerial_experiment import hil_run
    faults = [{"kind": "telemetry_drop", "vehicle": 0, "at_s": 12.0, "duration_s": 3.0}]
    sets = ("link.vehicle_base_port=24680", "link.client_base_port=24640", f"logging.directory={tmp_path}",
            "faults=" + _json.dumps(faults))
    hil = hil_run(os.path.join(ROOT, "config", "aerial.yaml"), "NTSM", "ntsm", True, False, 14.0, sets)
    assert hil["rc"] == 3, hil                       # the controller stops on a FAULTed client
    sim_log = read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0])
    fw_log = read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0])
    ev1 = [(r["t_s"], r["text"]) for _, r in sim_log.topic("/sim/events") if r["sysid"] == 1]
    c = aerial_config.load(os.path.join(ROOT, "config", "aerial.yaml"))["controller"]
    hold = [t for t, text in ev1 if "HOLD" in text.upper() and t >= 12.0]
    # the deadline of the lockstep test, plus 0.15 s for the scheduling stalls of two processes on
    # this VM (the simulator has shown 80-100 ms gaps between ticks, bench/soak.py)
    assert hold and hold[0] - 12.0 <= c["telemetry_stale_s"] + 3 * c["period_s"] + 0.15, (ev1[-4:], hold[:1])
    clients = [r for _, r in fw_log.topic("/aerial/client")]
    assert any(r["sysid"] == 1 and r["state"] == "FAULT" and "stale" in r["reason"] for r in clients), clients[-4:]
    assert not any(r["sysid"] == 2 and r["state"] == "FAULT" for r in clients)


@pytest.mark.system
def test_link_fault_rows_16_18_19_20_over_real_processes_read_back_from_the_mcap_files(tmp_path):
    """One signed HIL flight, four faults in turn, every reaction read from the two MCAP files:
    garbage on vehicle 1's telemetry (row 18) and NaN positions from it (row 19) leave both clients
    flying with finite tracking; a forged zero-thrust setpoint to vehicle 2 (row 20) is refused,
    counted and alarmed on; then nothing from its client reaches it (row 16): its own failsafe
    engages COM_OF_LOSS_T (+ 0.1 s) after the last setpoint it heard."""
    import glob
    import json as _json
    import math as _math
    import os

    from drivers.mcap_read import read_mcap
    from rig.aerial_experiment import hil_run
    faults = [{"kind": "garbage", "vehicle": 0, "at_s": 10.0, "duration_s": 1.0},
              {"kind": "nan_position", "vehicle": 0, "at_s": 11.5, "duration_s": 0.1},
              {"kind": "forged_setpoint", "vehicle": 1, "at_s": 12.0, "duration_s": 1.0},
              {"kind": "inbound_drop", "vehicle": 1, "at_s": 14.0, "duration_s": 4.0}]
    sets = ("link.vehicle_base_port=24690", "link.client_base_port=24650", f"logging.directory={tmp_path}",
            "link.signing_key_hex=" + "3c" * 32, "faults=" + _json.dumps(faults))
    hil = hil_run(os.path.join(ROOT, "config", "aerial.yaml"), "NTSM", "ntsm", True, False, 16.0, sets)
    sim_log = read_mcap(glob.glob(str(tmp_path / "*_multicopter_*.mcap"))[0])
    fw_log = read_mcap(glob.glob(str(tmp_path / "*_aerial_*.mcap"))[0])
    vehicles = sim_log.metadata["run_summary"]["vehicles"]
    clients = [r for _, r in fw_log.topic("/aerial/client")]
    # rows 18, 19: vehicle 1 flew on; everything the law saw was finite
    assert not any(r["sysid"] == 1 and r["state"] == "FAULT" for r in clients), clients
    rows = [r for _, r in fw_log.topic("/aerial/tracking")]
    assert rows and all(_math.isfinite(v) for r in rows for p in r["p_ned_m"] for v in p)
    assert vehicles[0]["counters"]["nan"] == 0
    # the controller counted the garbage on vehicle 1's link (as bad data, and as unknown ids where
    # random bytes after a start byte name an id the dialect lacks: its CRC cannot be checked),
    # and nothing on vehicle 2's
    d0, d1 = hil["rx_dropped"]
    assert d0["bad_data"] > 0 and d0["signature_refused"] == 0 and d0["other_system"] == 0, d0
    assert sum(d1.values()) == 0, d1
    # row 20: refused and alarmed on (the vehicle's events are in its MCAP)
    assert vehicles[1]["counters"]["bad_signature"] >= 40
    assert any(r["sysid"] == 2 and "ALARM" in r["text"] for _, r in sim_log.topic("/sim/events"))
    # row 16: the vehicle's own failsafe, COM_OF_LOSS_T after the last setpoint it heard
    fs = vehicles[1]["failsafes"]
    assert len(fs) == 1 and 13.9 < fs[0]["last_setpoint_t_s"] < 14.05, fs
    assert 1.0 <= fs[0]["t_s"] - fs[0]["last_setpoint_t_s"] <= 1.1, fs
    assert any(r["sysid"] == 2 and r["state"] == "FAULT" and "OFFBOARD" in r["reason"] for r in clients), clients
    assert hil["rc"] == 3
