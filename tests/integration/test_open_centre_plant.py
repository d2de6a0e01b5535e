"""The open-centre valve map against the simulator's hydraulics (an independent model: the plant
kernel integrates chamber and pump-line pressures, the pump regulator, the spool dynamics and
friction): spools held at the map's openings for rows of the digging plan must move the plant's
cylinders at about the planned speeds, where the conventional pump map, on the same machine,
gets them badly wrong."""
import math

import numpy as np
import pytest

from drivers.geometry import FrontGeometry
from firmware_py.excavator import ExcavatorController
from firmware_py.ident.gravity import true_parameters
from firmware_py.trajectory.digging import DiggingPass
from rig.cells import with_overrides
from rig.compensation import machine_config
from sim_hil.plants import excavator as ex

ROWS_S = (3.0, 5.0, 9.0, 12.0, 14.0, 16.0, 19.0)     # arm in, curl, boom lift with arm out, dump, back


def _held_speeds(app, cfg, dig, t):
    """Piston speeds (m/s) of the plant 1.0-1.5 s after the spools were set to the feed-forward
    alone (the overlap step plus the mapped opening) at the plan's row t, from rest at that pose."""
    p = ex.Params.from_config(cfg)
    geo = FrontGeometry.from_config(cfg["machine"])
    k = int(round(t / app.period_s))
    v_plan = [app.table[k][j][1] for j in range(3)]
    ov = cfg["hydraulics"]["valve"]["overlap_frac"]
    inv_n = 1.0 / cfg["controller"]["load_ff"]["area_exponent"]
    u = [math.copysign(ov + (1 - ov) * app.ff_open[k][j] ** inv_n, v_plan[j]) if abs(v_plan[j]) > 1e-5 else 0.0
         for j in range(3)]
    amps = [c / 1000.0 for c in app.spool_to_currents(u)]
    x = ex.holding_state(tuple(dig.joints(t)[:3]), p)
    h = 1.0 / cfg["simulation"]["plant_rate_hz"]
    speeds = []
    for i in range(int(round(1.5 / (10 * h)))):
        x = ex.rk4(x, amps, p, h, 10)
        if (i + 1) * 10 * h > 1.0:
            jac = geo.piston_displacements(x[0], x[1], x[2])[1]
            speeds.append([jac[j] * x[3 + j] for j in range(3)])
    return v_plan, np.mean(speeds, axis=0)


@pytest.mark.parametrize("machine", ["open_centre", "open_centre_negative_flow"])
def test_the_map_moves_the_plant_at_the_planned_speeds(cfg, machine):
    mcfg = machine_config(cfg, machine)
    geo = FrontGeometry.from_config(mcfg["machine"])
    dig = DiggingPass(geo, mcfg["digging"]["waypoints"])
    base = {"controller.law": "pid", "controller.load_ff.gain": {"boom": 1.0, "arm": 1.0, "bucket": 1.0}}
    with_load = ExcavatorController(with_overrides(mcfg, {**base, "controller.load_ff.mode": "model",
                                                          "controller.load_ff.gravity_groups": true_parameters(mcfg["machine"])}),
                                    reference=dig)
    pump_map = ExcavatorController(with_overrides(mcfg, {**base, "controller.load_ff.mode": "velocity",
                                                         "controller.load_ff.open_centre.enabled": False}), reference=dig)
    err_map, err_pump = [], []
    for t in ROWS_S:
        v_plan, v_map = _held_speeds(with_load, mcfg, dig, t)
        _, v_pump = _held_speeds(pump_map, mcfg, dig, t)
        for j in range(3):
            if abs(v_plan[j]) > 0.01:                      # the axes that really move at that row
                err_map.append(abs(v_map[j] / v_plan[j] - 1.0))
                err_pump.append(abs(v_pump[j] / v_plan[j] - 1.0))
    assert len(err_map) >= 10
    # measured here: median 3.4 % (positive flow) and 3.5 % (negative flow) against 98-100 % for
    # the pump map; the worst single axis is off by 43 % and 97 %
    assert np.median(err_map) < 0.10, sorted(err_map)
    assert np.median(err_pump) > 0.5, sorted(err_pump)
