"""The simulated hardware: servo lag, joint limits, tracker latency and noise."""
import math

import numpy as np
import pytest

from ctr_sim.plant import SimulatedRobot
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError

JOINTS = [0.010, 0.0, 0.027]


def test_first_order_servo_lag():
    plant = SimulatedRobot(inner_tube(), 0.05, 5.0, JOINTS, servo_time_constant=0.01, dt=1e-3)
    target = np.array([0.011, 0.0, 0.027])
    for _ in range(10):
        state = plant.step(target)
    # after one time constant a first-order lag covers 1 - 1/e of the step
    assert state.joints[0] - JOINTS[0] == pytest.approx(1e-3 * (1 - math.exp(-1)), rel=1e-9)


def test_limits_clip_setpoints_and_latency_delays_the_tracker():
    limits = [[0.0, 0.0105], [-0.5, 0.5], [0.005, 0.027]]
    plant = SimulatedRobot(inner_tube(), 0.05, 5.0, JOINTS, joint_limits=limits,
                           tracker_latency=3e-3, dt=1e-3)
    tips = [plant.state.tip]
    for _ in range(6):
        state = plant.step([0.02, 0.0, 0.027])
        tips.append(state.tip)
    assert state.joints[0] == pytest.approx(0.0105)
    assert np.allclose(state.tracked_tip, tips[-4])  # three ticks old
    assert state.tracked_time == pytest.approx(state.time - 3e-3)


def test_tracker_noise_is_seeded_and_has_the_requested_spread():
    def run(seed):
        plant = SimulatedRobot(inner_tube(), 0.05, 5.0, JOINTS, tracker_noise=20e-6, seed=seed)
        return np.array([plant.step(JOINTS).tracked_tip - plant.state.tip for _ in range(2000)])
    errors = run(1)
    assert np.array_equal(errors, run(1))
    assert np.std(errors[:, 0]) == pytest.approx(20e-6, rel=0.1)
    assert np.all(errors[:, 2] == 0.0)


def test_bad_setpoint_changes_nothing():
    plant = SimulatedRobot(inner_tube(), 0.03, 5.0, JOINTS)
    before = plant.state
    with pytest.raises(InputError, match="setpoint"):
        plant.step([np.nan, 0.0, 0.027])
    assert plant.state is before


def test_contact_force_is_reported():
    plant = SimulatedRobot(inner_tube(), 0.032, 500.0, JOINTS)
    assert plant.state.in_contact and plant.state.force > 0
    assert plant.state.solver_ok


def _pressed_wall(**options):
    from ctr_sim.robot import Robot
    from ctr_sim.wall import Wall

    robot = Robot(inner_tube(), steps=64)
    free = robot.free_tip(*JOINTS)
    return robot, Wall(free[0] - 2e-4, 5.0, reference_y=free[1], **options)


def test_tilted_wall_contact_sits_on_the_displaced_plane():
    robot, wall = _pressed_wall(normal_angle=0.1)
    contact = wall.solve(robot, JOINTS, 0.0)
    normal = np.array([math.cos(0.1), math.sin(0.1)])
    assert contact.converged and contact.in_contact and contact.force > 0
    assert normal @ np.array(contact.tip[:2]) == pytest.approx(
        wall.surface(0.0) + contact.force / wall.ke, abs=1e-12)


def test_friction_tilts_the_tip_force_by_mu_against_the_slip():
    robot, wall = _pressed_wall(friction=0.1)
    contact = wall.solve(robot, JOINTS, 0.0, slip_velocity=1e-3)    # sliding toward +Y
    fx, fy, _ = contact.wrench_base
    q2 = JOINTS[1]
    world = np.array([math.cos(q2) * fx - math.sin(q2) * fy, math.sin(q2) * fx + math.cos(q2) * fy])
    assert world[0] == pytest.approx(-contact.force)
    assert world[1] == pytest.approx(-0.1 * contact.force * math.tanh(1e3), rel=1e-9)
    assert contact.tip[0] == pytest.approx(wall.wall_x + contact.force / wall.ke, abs=1e-12)


def test_moving_wall_surface_follows_its_motion():
    _, wall = _pressed_wall(amplitude=1e-5, frequency=2.0)
    assert wall.surface(0.125) - wall.surface(0.0) == pytest.approx(1e-5)


def test_a_start_inside_the_wall_can_be_refused():
    with pytest.raises(InputError, match="inside the wall"):
        SimulatedRobot(inner_tube(), 0.032, 500.0, JOINTS, refuse_initial_contact=True)


class _CountedWall:
    """A wall that counts its contact solves."""

    def __init__(self, wall):
        self.wall, self.solves = wall, 0

    def solve(self, *args, **kwargs):
        self.solves += 1
        return self.wall.solve(*args, **kwargs)


def test_a_prepared_tick_is_the_tick_it_would_have_been():
    """SimulatedRobot.prepare: the next step toward the prepared setpoint takes its contact and
    does not solve; toward another it solves as if nothing had been prepared. Either way the
    states are those of a plant that only steps, bit for bit (tracker noise, the friction's
    stick point and the robot's solver memory included)."""
    from ctr_sim.robot import Robot
    from ctr_sim.wall import Wall

    free = Robot(inner_tube(), steps=64).free_tip(*JOINTS)
    wall = Wall(free[0] + 3e-5, 50.0, friction=0.2, reference_y=free[1])

    def plant():
        return SimulatedRobot(inner_tube(), wall.wall_x, wall.ke, JOINTS, wall=wall,
                              tracker_noise=1e-6, seed=4)

    stepped, prepared = plant(), plant()
    counted = prepared.wall = _CountedWall(prepared.wall)
    taken = 0
    for k in range(60):     # into the wall, then sliding along it
        setpoint = np.add(JOINTS, [2e-6 * min(k, 30), -1e-4 * max(0, k - 30), 0.0])
        other = k % 3 == 0
        if other:   # twice: the second must not take the first's solve for the memory
            prepared.prepare(setpoint + [2e-5, 0.0, 0.0])
        prepared.prepare(setpoint + [1e-5, 0.0, 0.0] if other else setpoint)
        assert prepared.prepared
        before = counted.solves
        a, b = stepped.step(setpoint), prepared.step(setpoint)
        assert counted.solves - before == (1 if other else 0)
        assert not prepared.prepared
        taken += not other
        for field in ("time", "joints", "tip", "tracked_tip", "tracked_time", "force",
                      "in_contact", "solver_ok", "tracked_fresh"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), (k, field)
        assert a.contact == b.contact
        assert stepped.robot.last_force == prepared.robot.last_force
    assert a.in_contact and a.force > 0.0 and taken == 40
