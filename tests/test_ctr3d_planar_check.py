"""The planar assumptions tested with the spatial model: no error is the planar contact."""
import math

import numpy as np
import pytest

from ctr_sim.planar_check import planar_force_estimate, solve_spatial_contact
from ctr_sim.robot import Robot
from ctr_sim.tube import inner_tube

JOINTS = (0.010, 0.05, 0.027)
KE = 500.0


@pytest.fixture(scope="module")
def setup():
    tube = inner_tube()
    wall_x = Robot(tube).free_tip(*JOINTS)[0] - 3e-4
    return tube, wall_x, Robot(tube).solve_contact(*JOINTS, wall_x, KE)


def test_no_joint_error_and_an_upright_wall_is_the_planar_contact(setup):
    tube, wall_x, planar = setup
    spatial = solve_spatial_contact(tube, *JOINTS, wall_x, KE)
    assert spatial.converged and planar.converged and planar.in_contact
    assert spatial.force == pytest.approx(planar.force, abs=5e-8)
    assert np.max(np.abs(spatial.tip[:2] - np.array(planar.tip[:2]))) < 1e-9
    assert spatial.tip[2] == 0.0
    estimate = planar_force_estimate(tube, *JOINTS, planar.tip[:2])
    assert estimate == pytest.approx(planar.force, rel=1e-6)


def test_a_joint_error_lifts_the_tip_out_of_the_plane_and_shortens_it(setup):
    tube, wall_x, planar = setup
    rows = [solve_spatial_contact(tube, *JOINTS, wall_x, KE, joint_error=math.radians(a))
            for a in (1.0, 2.0)]
    lift = [row.tip[2] for row in rows]
    shift = [np.hypot(*(row.tip[:2] - np.array(planar.tip[:2]))) for row in rows]
    assert all(row.converged for row in rows)
    assert lift[1] / lift[0] == pytest.approx(2.0, rel=0.01)   # first order in the angle
    assert shift[1] / shift[0] == pytest.approx(4.0, rel=0.02)  # second order in the angle


def test_a_soft_tilted_wall_pushes_along_its_normal(setup):
    # a wall much softer than the tube: the tip barely moves, f = ke (n . P_free - wall_x cos t)
    tube, wall_x, _ = setup
    tilt, soft = math.radians(5.0), 1e-4
    free = solve_spatial_contact(tube, *JOINTS, wall_x + 1.0, soft, wall_tilt=tilt)
    pressed = solve_spatial_contact(tube, *JOINTS, wall_x, soft, wall_tilt=tilt)
    normal = np.array([math.cos(tilt), 0.0, math.sin(tilt)])
    expected = soft * (normal @ free.tip - wall_x * math.cos(tilt))
    assert free.force == 0.0 and pressed.force == pytest.approx(expected, rel=1e-4)
