"""Excavator front kinematics: joint angles <-> bucket tip, joint angle <-> cylinder length.

This is the machine description both sides share, as they share the DBC: the
simulator uses it to turn link motion into cylinder motion, the controller to
turn resolver angles into piston displacements.  Pure functions, plain floats.

Conventions (counter-clockwise, the robotics convention):
  q1  boom line from the horizontal, + up            (paper: theta_boom = 90 deg - q1)
  q2  arm line relative to the boom line, - = arm-in (paper: theta_arm = -q2)
  q3  bucket line (pin Q -> tooth) relative to the arm line, - = curl
  phi = q1 + q2 + q3, the bucket attitude in the plane.
Origin at the boom-foot pin, x forward, y up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

JOINTS = ("boom", "arm", "bucket")


@dataclass(frozen=True)
class FrontGeometry:
    boom_length_m: float
    arm_length_m: float
    bucket_length_m: float
    # boom cylinder: base A on the frame, rod pin B on the boom (polar from the boom line)
    boom_base_xy_m: tuple[float, float]
    boom_rod_radius_m: float
    boom_rod_angle_rad: float
    # arm cylinder: C on the boom, D on the arm tail, both polar about the arm pin F
    arm_c_radius_m: float
    arm_c_angle_rad: float
    arm_d_radius_m: float
    arm_d_angle_rad: float
    # bucket four-bar, arm frame (origin F, x towards the bucket pin Q)
    bucket_base_xy_m: tuple[float, float]
    guide_pivot_xy_m: tuple[float, float]
    guide_link_m: float
    connect_link_m: float
    bucket_n_radius_m: float
    bucket_n_angle_rad: float
    upper_branch: bool
    cyl_min_length_m: tuple[float, float, float]
    cyl_stroke_m: tuple[float, float, float]

    @staticmethod
    def from_config(machine: dict) -> "FrontGeometry":
        links = machine["links"]
        pins = machine["pin_geometry"]
        cyl = machine["cylinders"]
        b, a, k = pins["boom"], pins["arm"], pins["bucket"]
        e = k["E_base"]
        ea = math.radians(e["a_deg"])
        return FrontGeometry(
            boom_length_m=links["boom"]["length_m"],
            arm_length_m=links["arm"]["length_m"],
            bucket_length_m=links["bucket"]["length_m"],
            boom_base_xy_m=tuple(b["A_m"]),
            boom_rod_radius_m=b["rB_m"],
            boom_rod_angle_rad=math.radians(b["aB_deg"]),
            arm_c_radius_m=a["rC_m"],
            arm_c_angle_rad=math.radians(a["aC_deg"]),
            arm_d_radius_m=a["rD_m"],
            arm_d_angle_rad=math.radians(a["aD_deg"]),
            bucket_base_xy_m=(e["r_m"] * math.cos(ea), e["r_m"] * math.sin(ea)),
            guide_pivot_xy_m=tuple(k["K_guide_pivot_m"]),
            guide_link_m=k["l_guide_KJ_m"],
            connect_link_m=k["l_connect_JN_m"],
            bucket_n_radius_m=k["N_on_bucket"]["r_m"],
            bucket_n_angle_rad=math.radians(k["N_on_bucket"]["a_deg"]),
            upper_branch=k["J_branch"] == "upper",
            cyl_min_length_m=tuple(cyl[j]["min_length_m"] for j in JOINTS),
            cyl_stroke_m=tuple(cyl[j]["stroke_m"] for j in JOINTS),
        )

    # ---- forward / inverse kinematics -------------------------------------------------
    def bucket_pin(self, q1: float, q2: float) -> tuple[float, float]:
        a12 = q1 + q2
        return (self.boom_length_m * math.cos(q1) + self.arm_length_m * math.cos(a12),
                self.boom_length_m * math.sin(q1) + self.arm_length_m * math.sin(a12))

    def tip(self, q1: float, q2: float, q3: float) -> tuple[float, float]:
        x, y = self.bucket_pin(q1, q2)
        phi = q1 + q2 + q3
        return x + self.bucket_length_m * math.cos(phi), y + self.bucket_length_m * math.sin(phi)

    def inverse(self, tip_x_m: float, tip_y_m: float, attitude_rad: float) -> tuple[float, float, float]:
        """Joint angles that put the tooth at (x, y) with bucket attitude phi (elbow up)."""
        xa = tip_x_m - self.bucket_length_m * math.cos(attitude_rad)
        ya = tip_y_m - self.bucket_length_m * math.sin(attitude_rad)
        l1, l2 = self.boom_length_m, self.arm_length_m
        r2 = xa * xa + ya * ya
        c2 = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise ValueError(f"bucket pin ({xa:.3f}, {ya:.3f}) m is out of reach")
        q2 = -math.acos(c2)  # arm folded below the boom line (excavator elbow)
        q1 = math.atan2(ya, xa) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
        return q1, q2, attitude_rad - q1 - q2

    # ---- cylinder lengths and their derivatives d(length)/d(angle) ------------------------
    def boom_cylinder(self, q1: float) -> tuple[float, float]:
        ax, ay = self.boom_base_xy_m
        return boom_cylinder(ax, ay, self.boom_rod_radius_m, self.boom_rod_angle_rad, q1)

    def arm_cylinder(self, q2: float) -> tuple[float, float]:
        return arm_cylinder(self.arm_c_radius_m, self.arm_c_angle_rad, self.arm_d_radius_m, self.arm_d_angle_rad, q2)

    def bucket_cylinder(self, q3: float) -> tuple[float, float]:
        kx, ky = self.guide_pivot_xy_m
        ex, ey = self.bucket_base_xy_m
        length, dlen = bucket_cylinder(self.arm_length_m, self.bucket_n_radius_m, self.bucket_n_angle_rad, kx, ky,
                                       self.guide_link_m, self.connect_link_m, ex, ey, self.upper_branch, q3)
        if length != length:
            raise ValueError(f"bucket linkage cannot close at q3 = {math.degrees(q3):.1f} deg")
        return length, dlen

    def cylinders(self, q1: float, q2: float, q3: float):
        """((len_boom, len_arm, len_bucket), (dlen/dq per joint)) in m and m/rad."""
        lb, jb = self.boom_cylinder(q1)
        la, ja = self.arm_cylinder(q2)
        lk, jk = self.bucket_cylinder(q3)
        return (lb, la, lk), (jb, ja, jk)

    def piston_displacements(self, q1: float, q2: float, q3: float):
        """Piston displacement from the fully retracted position (m), and d/dq (m/rad)."""
        (lb, la, lk), jac = self.cylinders(q1, q2, q3)
        m = self.cyl_min_length_m
        return (lb - m[0], la - m[1], lk - m[2]), jac


# ---- the pin geometry as plain scalar functions --------------------------------------------
# Written in the subset numba compiles: the simulator's plant kernel (sim_hil/plants/
# excavator_kernel.py) compiles these same functions, the controller runs them as Python, so the
# machine is described once.  Each returns (cylinder length m, d length / d joint angle m/rad).

def boom_cylinder(ax: float, ay: float, rod_radius: float, rod_angle: float, q1: float):
    """Base A = (ax, ay) on the frame, rod pin B polar from the boom line."""
    ang = q1 + rod_angle
    bx = rod_radius * math.cos(ang)
    by = rod_radius * math.sin(ang)
    dx, dy = bx - ax, by - ay
    length = math.sqrt(dx * dx + dy * dy)
    # dB/dq1 = (-by, bx)
    return length, (dx * -by + dy * bx) / length


def arm_cylinder(rc: float, ac: float, rd: float, ad: float, q2: float):
    """C on the boom, D on the arm tail, both polar about the arm pin F."""
    gamma = ac - ad - q2  # angle between FC and FD
    l2 = rc * rc + rd * rd - 2.0 * rc * rd * math.cos(gamma)
    length = math.sqrt(l2)
    return length, -rc * rd * math.sin(gamma) / length


def bucket_cylinder(arm_length: float, rn: float, an: float, kx: float, ky: float, guide: float, connect: float,
                    ex: float, ey: float, upper: bool, q3: float):
    """The bucket four-bar in the arm frame (origin F, x towards the bucket pin Q): N on the
    bucket (polar about Q), guide link K-J, connecting link J-N, cylinder E-J.  (nan, nan) where
    the linkage cannot close."""
    ang = q3 + an
    nx, ny = arm_length + rn * math.cos(ang), rn * math.sin(ang)
    dnx, dny = -rn * math.sin(ang), rn * math.cos(ang)
    dx, dy = nx - kx, ny - ky
    d = math.sqrt(dx * dx + dy * dy)
    along = (guide * guide - connect * connect + d * d) / (2.0 * d)
    h2 = guide * guide - along * along
    if h2 < 0.0:
        return math.nan, math.nan
    h = math.sqrt(h2)
    mx, my = kx + along * dx / d, ky + along * dy / d
    # the branch with the larger y is 'upper'; pick it by the sign of the perpendicular
    jx1, jy1 = mx - h * dy / d, my + h * dx / d
    jx2, jy2 = mx + h * dy / d, my - h * dx / d
    if (jy1 >= jy2) == upper:
        jx, jy = jx1, jy1
    else:
        jx, jy = jx2, jy2
    # implicit differentiation of |J-K| = guide, |J-N| = connect:
    #   (J-K).dJ = 0,  (J-N).(dJ - dN) = 0
    ux, uy = jx - kx, jy - ky
    vx, vy = jx - nx, jy - ny
    det = ux * vy - uy * vx
    rhs = vx * dnx + vy * dny
    djx = -uy * rhs / det
    djy = ux * rhs / det
    cx, cy = jx - ex, jy - ey
    length = math.sqrt(cx * cx + cy * cy)
    return length, (cx * djx + cy * djy) / length
