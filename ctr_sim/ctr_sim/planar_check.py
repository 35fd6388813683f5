"""The planar assumptions of the studies, tested with the spatial model (static, one contact).

The robot of Fig. 4.1 (rigid shaft through the entry port at angle q2 in the world X-Y plane,
tube exposed by q3) is put into 3-D with one tube (:mod:`ctr_sim.ctr3d`): its rotation joint off
by ``joint_error`` (the tube turned about its own axis, so its precurvature leaves the plane), and
the spring wall's normal tilted out of the plane by ``wall_tilt`` (about the world Y axis). The
planar plant and estimator assume both are zero. :func:`planar_assumption_report` says what the
errors do to the quantities the planar estimator and controller work with: the in-plane tip
position (tracked), the contact force (estimated and controlled) and the out-of-plane tip
position the planar model cannot see.

Frames: the spatial base frame sits at the shaft end with z_s along the shaft, x_s the planar
tube frame's y (the side the tube curves to) and y_s = +Z (world, out of the plane).
"""
import math
from dataclasses import dataclass

import numpy as np

from .robot import Robot, world_to_base
from .rod import solve_rod
from .spatial_plant import solve_spatial, spatial_tube

MAX_ITERATIONS = 30
FORCE_TOLERANCE = 1e-12  # N
ANGLES_DEG = (1.0, 2.0, 5.0)


@dataclass
class SpatialContact:
    """The robot on the (tilted) wall in 3-D: converged, force (N), tip (X, Y, Z) in m."""

    converged: bool
    force: float
    tip: np.ndarray
    message: str = ""


def solve_spatial_contact(tube, q1: float, q2: float, q3: float, wall_x: float, ke: float,
                          joint_error: float = 0.0, wall_tilt: float = 0.0) -> SpatialContact:
    """Frictionless contact of the spatial robot with the spring wall n . P = wall_x cos(tilt).

    n = (cos tilt, 0, sin tilt): the wall is turned about its own line X = wall_x in the plane,
    so its trace in the robot's plane stays where the planar model has it. The force on the tip
    is -f n with f = ke (n . P - wall_x cos tilt) >= 0 (Eq. 4.1 with the wall's own normal),
    solved as the spatial plant does (:func:`ctr_sim.spatial_plant.solve_spatial`).
    """
    normal = np.array([math.cos(wall_tilt), 0.0, math.sin(wall_tilt)])
    result = solve_spatial(spatial_tube(tube, q3), q1, q2, joint_error, normal,
                           wall_x * math.cos(wall_tilt), ke)
    return SpatialContact(result.converged, result.force, result.tip, result.message)


def planar_force_estimate(tube, q1: float, q2: float, q3: float, tip_xy) -> float:
    """Magnitude of the tip force (N) the planar model needs to put its tip at ``tip_xy``.

    What a planar continuum estimator reads from a tracked in-plane tip position with the joint
    encoders: Newton on the base-frame tip force (fx, fy), no tip moment (point contact).
    """
    exposed = tube.exposed(q3)
    target = world_to_base((q1, q2), (tip_xy[0], tip_xy[1], 0.0))[:2]
    force = np.zeros(2)
    for _ in range(MAX_ITERATIONS):
        solution = solve_rod(exposed, force[0], force[1], 0.0, compliance=True)
        if not solution.success:
            raise RuntimeError(f"planar estimate did not converge: {solution.message}")
        step = np.linalg.solve(solution.compliance[:2, :2], target - solution.tip[:2])
        force += step
        if np.abs(step).max() <= FORCE_TOLERANCE:
            return float(np.hypot(*force))
    raise RuntimeError("planar estimate did not converge")


def planar_assumption_report(tube, q1: float, q2: float, q3: float, wall_x: float, ke: float,
                             angles_deg=ANGLES_DEG) -> dict:
    """What a rotation-joint error and a tilted wall do, against the planar model.

    Returns ``{"planar": {...}, "joint_error": [...], "wall_tilt": [...]}``; each row gives the
    angle (deg), the true force and its error against the planar plant's force (N and
    relative), the force a planar estimator reads from the in-plane tip (N) and its error against
    the true force, the in-plane tip shift (m) and the out-of-plane tip position Z (m).
    """
    planar = Robot(tube).solve_contact(q1, q2, q3, wall_x, ke)
    if not planar.converged:
        raise RuntimeError(f"planar contact did not converge: {planar.message}")
    reference = np.array(planar.tip[:2])

    def row(angle, contact):
        shift = float(np.hypot(*(contact.tip[:2] - reference)))
        return {"angle_deg": angle, "converged": contact.converged, "force": contact.force,
                "force_error": contact.force - planar.force,
                "force_error_relative": (contact.force - planar.force) / planar.force
                if planar.force else math.nan,
                "estimated_force": (estimate := planar_force_estimate(tube, q1, q2, q3,
                                                                      contact.tip[:2])),
                "estimate_error_relative": (estimate - contact.force) / contact.force,
                "in_plane_tip_shift": shift, "out_of_plane_tip": float(contact.tip[2])}

    args = (tube, q1, q2, q3, wall_x, ke)
    return {"planar": {"force": planar.force, "tip": list(planar.tip[:2])},
            "joint_error": [row(a, solve_spatial_contact(*args, joint_error=math.radians(a)))
                            for a in angles_deg],
            "wall_tilt": [row(a, solve_spatial_contact(*args, wall_tilt=math.radians(a)))
                          for a in angles_deg]}


#: The studies' contact geometry (the mechanics bench): q1, q2, q3, the wall 0.3 mm inside the
#: free tip, and the soft, medium and hard walls of ``ctr demo``.
STUDY_JOINTS = (0.010, 0.05, 0.027)
STUDY_PENETRATION = 3e-4  # m
STUDY_STIFFNESSES = (5.0, 500.0, 5e6)  # N/m


def study_report(tube=None) -> dict:
    """:func:`planar_assumption_report` for the studies' geometry, one entry per wall."""
    from .tube import inner_tube

    tube = tube or inner_tube()
    wall_x = Robot(tube).free_tip(*STUDY_JOINTS)[0] - STUDY_PENETRATION
    return {f"{ke:g}": planar_assumption_report(tube, *STUDY_JOINTS, wall_x, ke)
            for ke in STUDY_STIFFNESSES}


if __name__ == "__main__":
    import json

    print(json.dumps(study_report(), indent=1, default=float))
