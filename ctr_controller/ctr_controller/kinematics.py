"""Kinematics of the hybrid robot (Fig. 4.1) in the deformed configuration, for Eq. (4.11).

Geometry as in :mod:`ctr_sim.robot`: the shaft pivots in the entry port O (world origin) at angle
``q2``, its distal end at ``q1`` along it carries the tube base frame, and the tube exposes its
distal ``q3``. The controller needs the tip's response to a joint increment while the tip load
is held (the world wrench does not change during the increment): the contact then changes the
load through the resultant stiffness of Eq. (4.5)-(4.6), which the force loop handles. So

    d p_tip = J(q, w) dq + C_world dw,      J = d p_tip / d q at constant world wrench w,

with three contributions per joint (ẑ× is the 90-degree rotation, C_b the base-frame tip
compliance K^-1, f_b the base-frame tip force):

* insertion ``q1`` translates everything along the shaft: R(q2) e_x;
* rotation ``q2`` turns everything about O: ẑ×p, and turns the base frame under the fixed world
  load, so the load seen by the tube turns by -dq2: C_b (-ẑ×f_b), mapped by R(q2);
* extension ``q3`` adds tube at the base (the distal material keeps its place on the tube): the
  base frame's tip moves by dq3 e_x, and everything distal of the new piece turns by the loaded
  base curvature kappa_b dq3 = (1/r(S - q3) + m(0)/EI(S - q3)) dq3, with the same load-turning
  term scaled by kappa_b.

The tests check this against finite differences of the rod at constant world load and against
the contact plant (with the exact compliance, the linear model predicts the force change).
"""
import math

import numpy as np


def world_force(q2, wrench_base):
    """World tip force (FX, FY) from the base-frame wrench (fx, fy, m)."""
    c, s = math.cos(q2), math.sin(q2)
    fx, fy = float(wrench_base[0]), float(wrench_base[1])
    return np.array([c * fx - s * fy, s * fx + c * fy])


def world_compliance(q2, compliance_base):
    """Translational tip compliance in the world frame under a pure tip force (m/N, 2x2).

    ``compliance_base`` is the 3x3 base-frame compliance K^-1 (Ch. 3); a contact point carries
    no moment, so only the force columns and position rows enter: R C R^T.
    """
    c, s = math.cos(q2), math.sin(q2)
    (a, b, _), (d, e, _), _ = np.asarray(compliance_base, dtype=float).tolist()
    # R C: rows (c a - s d, c b - s e), (s a + c d, s b + c e); then times R^T
    ra, rb = c * a - s * d, c * b - s * e
    rd, re = s * a + c * d, s * b + c * e
    return np.array([[ra * c - rb * s, ra * s + rb * c], [rd * c - re * s, rd * s + re * c]])


def base_moment(tip_base, wrench_base):
    """m(0) = m_t + f_y x_t - f_x y_t, the bending moment at the tube base (Eq. 2.1)."""
    return wrench_base[2] + wrench_base[1] * tip_base[0] - wrench_base[0] * tip_base[1]


def base_curvature(tube, q3, tip_base, wrench_base):
    """Loaded curvature at the tube base, 1/r + m(0)/EI at arc length S - q3 (1/m)."""
    s = tube.length - q3
    ei = tube.flexural_rigidity_base + (tube.flexural_rigidity_tip -
                                        tube.flexural_rigidity_base) * s / tube.length
    precurvature = 0.0 if tube.is_straight else \
        1.0 / (tube.radius_base + (tube.radius_tip - tube.radius_base) * s / tube.length)
    return precurvature + base_moment(tip_base, wrench_base) / ei


def tip_jacobian(tube, joints, tip_base, wrench_base, compliance_base):
    """d(X, Y, theta)_tip / d(q1, q2, q3) at constant world tip wrench, 3x3.

    Parameters
    ----------
    tube : ctr_sim.tube.Tube
        The whole tube (for the curvature and EI at the base of the exposed part).
    joints : array_like, shape (3,)
    tip_base : array_like, shape (3,)
        Loaded tip pose (x, y, theta) in the base frame (the tracked tip).
    wrench_base : array_like, shape (3,)
        Tip wrench (fx, fy, m) in the base frame (the estimate).
    compliance_base : array_like, shape (3, 3)
        Base-frame tip compliance d(x, y, theta)/d(fx, fy, m) at this load (K^-1).
    """
    q1, q2, q3 = (float(v) for v in joints)
    c, s = math.cos(q2), math.sin(q2)
    x, y = float(tip_base[0]), float(tip_base[1])
    fx, fy, moment = np.asarray(wrench_base, dtype=float).tolist()
    # response of the tip pose to the load turning by -1 rad in the base frame: C (-ẑ×f)
    turn_x, turn_y, turn_theta = (row[0] * fy - row[1] * fx for row in
                                  np.asarray(compliance_base, dtype=float).tolist())
    kappa = base_curvature(tube, q3, (x, y), (fx, fy, moment))   # floats: no numpy scalars
    world_x, world_y = c * (q1 + x) - s * y, s * (q1 + x) + c * y
    # base-frame columns, then rotated by R(q2)
    rot2_x, rot2_y = turn_x, turn_y
    ext_x, ext_y = 1.0 + kappa * (-y + turn_x), kappa * (x + turn_y)
    return np.array([
        [c, -world_y + c * rot2_x - s * rot2_y, c * ext_x - s * ext_y],
        [s, world_x + s * rot2_x + c * rot2_y, s * ext_x + c * ext_y],
        [0.0, 1.0 + turn_theta, kappa * (1.0 + turn_theta)]])


#: Grid points per moving joint of :func:`reachable_y`.
WORKSPACE_POINTS = 9


def reachable_y(tube, joint_limits, active, joints) -> tuple:
    """(min, max) world Y of the unloaded tip with the ``active`` joints over their limits.

    The other joints stay at ``joints``. A grid of :data:`WORKSPACE_POINTS` per joint: the
    free tip moves smoothly with the joints, so its extremes lie on the grid's edges or
    between neighbouring points, well inside the margin a reference needs anyway.
    """
    import itertools

    from ctr_sim.robot import Robot

    robot = Robot(tube)
    limits = np.asarray(joint_limits, dtype=float)
    axes = [np.linspace(*limits[i], WORKSPACE_POINTS) if i in set(int(a) for a in active)
            else [float(joints[i])] for i in range(3)]
    ys = [robot.free_tip(q1, q2, q3)[1] for q1, q2, q3 in itertools.product(*axes)]
    return float(min(ys)), float(max(ys))
