"""A real MAVLink client accepts our vehicles as PX4: MAVSDK (PyPI `mavsdk`, the native binding)
connects to each of two vehicles, sees health OK, arms, starts offboard and flies a setpoint."""
import json
import os
import sys

import pytest

from tests.aerial.conftest import vehicles
from drivers.children import run_child

pytestmark = pytest.mark.system
HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
BIN = os.path.dirname(sys.executable)
VPORT, CPORT = 24680, 24640

pytest.importorskip("mavsdk")


@pytest.fixture
def sim(tmp_path):
    with vehicles(tmp_path, VPORT, CPORT, 60) as p:
        yield p


@pytest.mark.parametrize("i", [0, 1])
def test_mavsdk_flies_each_vehicle_in_offboard(sim, i):
    r = run_child([sys.executable, os.path.join(HERE, "mavsdk_fly.py"), str(CPORT + i), "-1.5"],
                       capture_output=True, text=True, timeout=60)
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")), None)
    assert line, r.stdout[-2000:] + r.stderr[-2000:]
    res = json.loads(line[len("RESULT "):])
    assert res["connected"] and res["system_id"] == i + 1
    assert res["health_ok"] and res["armed"]
    assert res["flight_mode"] == "OFFBOARD", res
    n, e, d = res["position_ned_m"]
    assert abs(d + 1.5) < 0.15 and abs(n) < 0.2 and abs(e) < 0.2, res
    assert res["flight_mode_after_stop"] != "OFFBOARD", res     # MAVSDK's stop() switches to Hold
