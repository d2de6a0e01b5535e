"""The Foxglove frames put the teeth where the plant's kinematics put them: the transforms are
composed here with rotation matrices (numpy), independently of drivers/foxglove.py."""
import math

import numpy as np
import pytest

from drivers.foxglove import FRAME_TRANSFORMS_SCHEMA, SCENE_UPDATE_SCHEMA, frame_transforms, scene_update
from drivers.geometry import FrontGeometry


def _matrix(tf):
    x, y, z, w = (tf["rotation"][k] for k in "xyzw")
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = [tf["translation"][k] for k in "xyz"]
    return m


def _teeth_in_world(msg):
    by_child = {t["child_frame_id"]: t for t in msg["transforms"]}
    m, frame = np.eye(4), "teeth"
    while frame != "world":
        t = by_child[frame]
        m = _matrix(t) @ m
        frame = t["parent_frame_id"]
    return m[:3, 3]


@pytest.mark.parametrize("q", [(0.3, -1.2, -0.9), (0.7, -2.1, -0.2), (-0.1, -0.6, -1.8)])
@pytest.mark.parametrize("swing", [0.0, 0.8])
def test_teeth_frame_is_the_plants_tip(base_cfg, q, swing):
    geo = FrontGeometry.from_config(base_cfg["machine"])
    links = [base_cfg["machine"]["links"][j]["length_m"] for j in ("boom", "arm", "bucket")]
    p = _teeth_in_world(frame_transforms(1_500_000_000, q, swing, links))
    x, y = geo.tip(*q)
    # plant plane (x forward, y up) -> Foxglove (x, z), turned about z by the swing
    assert p == pytest.approx([x * math.cos(swing), x * math.sin(swing), y], abs=1e-9)


def test_titles_are_foxgloves_and_the_scene_names_every_body(base_cfg):
    assert FRAME_TRANSFORMS_SCHEMA["title"] == "foxglove.FrameTransforms"
    assert SCENE_UPDATE_SCHEMA["title"] == "foxglove.SceneUpdate"
    msg = frame_transforms(2_000_000_123, (0.1, -1.0, -1.0), 0.0, (5.68, 2.92, 1.46))
    assert all(t["timestamp"] == {"sec": 2, "nsec": 123} for t in msg["transforms"])
    scene = scene_update(0, (5.68, 2.92, 1.46), [(7.6, -1.95), (3.6, -1.95)])
    ids = {e["id"]: e for e in scene["entities"]}
    assert {"boom", "arm", "bucket", "upper_structure", "task_line"} == set(ids)
    assert ids["boom"]["frame_locked"] and ids["boom"]["cubes"][0]["size"]["x"] == 5.68
    assert [(p["x"], p["z"]) for p in ids["task_line"]["lines"][0]["points"]] == [(7.6, -1.95), (3.6, -1.95)]
