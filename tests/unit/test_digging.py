"""The digging pass (paper 003, Fig. 5): Cartesian teeth path -> joint angles by inverse kinematics."""
import math

import pytest

from drivers.geometry import FrontGeometry
from firmware_py.trajectory.digging import DiggingPass


@pytest.fixture
def dig(base_cfg):
    return DiggingPass(FrontGeometry.from_config(base_cfg["machine"]), base_cfg["digging"]["waypoints"])


def test_forward_kinematics_of_the_planned_joints_is_the_path(dig):
    for k in range(0, 221):
        t = k * 0.1
        x, y, att, _ = dig.pose(t)
        q = dig.joints(t)
        tx, ty = dig.geo.tip(*q)
        assert (tx, ty) == (pytest.approx(x, abs=1e-9), pytest.approx(y, abs=1e-9))
        assert q[0] + q[1] + q[2] == pytest.approx(att, abs=1e-9)


def test_passes_through_its_waypoints_and_rests_at_both_ends(dig, base_cfg):
    for w in base_cfg["digging"]["waypoints"]:
        x, y, att, sw = dig.pose(w[0])
        assert (x, y, math.degrees(att), math.degrees(sw)) == pytest.approx(tuple(w[1:]), abs=1e-9)
    for t in (0.0, dig.duration_s):
        a, b = dig.joints(t - 1e-3 if t else t), dig.joints(t + 1e-3 if not t else t)
        assert max(abs(u - v) for u, v in zip(a, b)) < 1e-6   # zero speed at the ends


def test_joint_plans_have_the_papers_shapes(dig):
    """Fig. 5: boom and swing rise then fall; arm and bucket fall then rise."""
    ts = [k * 0.1 for k in range(int(dig.duration_s * 10) + 1)]
    qs = [dig.joints(t) for t in ts]
    sw = [dig.swing_rad(t) for t in ts]
    for series, shape in ((sw, "peak"), ([q[0] for q in qs], "peak"), ([q[1] for q in qs], "valley"),
                          ([q[2] for q in qs], "valley")):
        i = series.index(max(series) if shape == "peak" else min(series))
        assert 0 < i < len(series) - 1
        ends = (series[0], series[-1])
        extreme = series[i]
        assert all((extreme - e) * (1 if shape == "peak" else -1) > math.radians(5) for e in ends)


def test_a_pass_outside_the_strokes_is_refused(base_cfg):
    geo = FrontGeometry.from_config(base_cfg["machine"])
    w = [list(r) for r in base_cfg["digging"]["waypoints"]]
    w[3][3] = -60.0    # bucket opened far past its stroke while dragging
    with pytest.raises(ValueError, match="bucket cylinder"):
        DiggingPass(geo, w)
