"""The excavator's geometry as Foxglove's 3D panel reads it: foxglove.FrameTransforms (world ->
swing -> boom -> arm -> bucket -> teeth) and foxglove.SceneUpdate (the links as boxes that
follow their frames, the cylinders' base pins, the task line).  JSON encoding; Foxglove knows a
channel by its schema's title, so the titles are the official names and the properties the
subset of the official schemas we fill.

Axes: the plant works in the vertical plane (x forward from the boom foot, y up); Foxglove's world
is z-up, so plant (x, y) -> Foxglove (x, z), and a plant angle (counter-clockwise, x towards
up) is a rotation about Foxglove's -y axis.  The swing turns the whole front about z.
Pure functions: no I/O.
"""
from __future__ import annotations

import math

_VEC3 = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_TIME = {"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                                          "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}
_COLOR = {"type": "object", "properties": {k: {"type": "number"} for k in "rgba"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}

FRAME_TRANSFORMS_SCHEMA = {
    "title": "foxglove.FrameTransforms", "type": "object",
    "properties": {"transforms": {"type": "array", "items": {
        "type": "object", "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"},
                                         "child_frame_id": {"type": "string"}, "translation": _VEC3,
                                         "rotation": _QUAT}}}}}

SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "properties": {
        "deletions": {"type": "array", "items": {"type": "object"}},
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"},
            "lifetime": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "frame_locked": {"type": "boolean"},
            "cubes": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
            "spheres": {"type": "array", "items": {"type": "object", "properties": {
                "pose": _POSE, "size": _VEC3, "color": _COLOR}}},
            "lines": {"type": "array", "items": {"type": "object", "properties": {
                "type": {"type": "integer"}, "pose": _POSE, "thickness": {"type": "number"},
                "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": _VEC3},
                "color": _COLOR}}}}}}}}

LINKS = ("boom", "arm", "bucket")


def _time(t_ns: int) -> dict:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _about_minus_y(angle_rad: float) -> dict:
    return {"x": 0.0, "y": -math.sin(angle_rad / 2), "z": 0.0, "w": math.cos(angle_rad / 2)}


def _about_z(angle_rad: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(angle_rad / 2), "w": math.cos(angle_rad / 2)}


def _identity() -> dict:
    return {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def frame_transforms(t_ns: int, joint_angle_rad, swing_rad: float, link_length_m) -> dict:
    """world -> swing -> boom -> arm -> bucket -> teeth for joint angles (boom, arm, bucket;
    relative, as the resolvers read them) and the link lengths (boom, arm, bucket)."""
    stamp = _time(t_ns)
    l1, l2, l3 = link_length_m
    chain = (("world", "swing", (0.0, 0.0, 0.0), _about_z(swing_rad)),
             ("swing", "boom", (0.0, 0.0, 0.0), _about_minus_y(joint_angle_rad[0])),
             ("boom", "arm", (l1, 0.0, 0.0), _about_minus_y(joint_angle_rad[1])),
             ("arm", "bucket", (l2, 0.0, 0.0), _about_minus_y(joint_angle_rad[2])),
             ("bucket", "teeth", (l3, 0.0, 0.0), _identity()))
    return {"transforms": [{"timestamp": stamp, "parent_frame_id": p, "child_frame_id": c,
                            "translation": {"x": x, "y": y, "z": z}, "rotation": q}
                           for p, c, (x, y, z), q in chain]}


def _cube(centre, size, rgba) -> dict:
    return {"pose": {"position": dict(zip("xyz", centre)), "orientation": _identity()},
            "size": dict(zip("xyz", size)), "color": dict(zip("rgba", rgba))}


def scene_update(t_ns: int, link_length_m, task_line_m=None) -> dict:
    """The machine's bodies, each locked to its frame, and the task line (plant x, y points)
    fixed in the world."""
    stamp = _time(t_ns)
    forever = {"sec": 0, "nsec": 0}
    colours = {"boom": (0.95, 0.7, 0.1, 1.0), "arm": (0.9, 0.6, 0.05, 1.0), "bucket": (0.3, 0.3, 0.3, 1.0)}
    widths = {"boom": (0.6, 0.7), "arm": (0.45, 0.5), "bucket": (1.2, 0.35)}
    ents = [{"timestamp": stamp, "frame_id": "swing", "id": "upper_structure", "lifetime": forever, "frame_locked": True,
             "cubes": [_cube((-2.0, 0.0, -0.6), (4.2, 2.9, 2.2), (0.85, 0.65, 0.1, 0.6))], "spheres": [], "lines": []}]
    for name, length in zip(LINKS, link_length_m):
        w, h = widths[name]
        ents.append({"timestamp": stamp, "frame_id": name, "id": name, "lifetime": forever, "frame_locked": True,
                     "cubes": [_cube((length / 2, 0.0, 0.0), (length, w, h), colours[name])],
                     "spheres": [{"pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _identity()},
                                  "size": {"x": 0.25, "y": w + 0.1, "z": 0.25}, "color": {"r": 0.2, "g": 0.2, "b": 0.2, "a": 1.0}}],
                     "lines": []})
    if task_line_m:
        ents.append({"timestamp": stamp, "frame_id": "world", "id": "task_line", "lifetime": forever, "frame_locked": False,
                     "cubes": [], "spheres": [],
                     "lines": [{"type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": _identity()},
                                "thickness": 0.04, "scale_invariant": False,
                                "points": [{"x": x, "y": 0.0, "z": y} for x, y in task_line_m],
                                "color": {"r": 0.1, "g": 0.8, "b": 0.2, "a": 1.0}}]})
    return {"deletions": [], "entities": ents}
