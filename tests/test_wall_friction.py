"""Coulomb friction of the plant's wall (ctr_sim.wall): stick, slip and fuzz finding F10.

F10 (/work/notes/fuzz-findings.md): a tube pushing into a tilted rough wall nearly along its
stiff axis, its joints settling under the servo lag, reported 12.6, 104.6, 3.4 mN on ticks with
the joints at rest. The references here are independent of the shooting solver: the stuck and
sliding contacts solved afresh by ``scipy.integrate.solve_bvp``, the Coulomb cone, and the
frictionless wall as the limit mu -> 0.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_bvp

from ctr_sim.plant import SimulatedRobot
from ctr_sim.robot import Robot
from ctr_sim.tube import Tube, inner_tube
from ctr_sim.wall import Wall

#: The F10 case (seed 2000083): the fuzz tube, its wall, servo lag and rate.
F10_TUBE = Tube(0.04599238374923126, 4.113214113031008e-4, 4.113214113031008e-4,
                0.1917202223391108, 0.15007335410411957)
F10_WALL = dict(wall_x=0.04075573069937338, ke=163338.04705100396, friction=0.1508076910281727,
                normal_angle=-0.11485790428841239, reference_y=-0.005243883844985837)
F10_TOUCH = [0.015434576, -0.1765214, 0.02571348067855465]     # tip just on the wall
F10_HELD = [0.0154348787, -0.176527122, 0.02571348067855465]    # where the servos settle
F10_SERVO = 0.002099187641085331
F10_DT = 1.0 / 774.4729245576139
JOINTS = [0.010, 0.0, 0.027]
TICKS = 60


def plate_force(contact, normal_angle):
    """(normal, tangential) force of the wall on the tip, N: the world force from the base
    wrench and the joints' q2 (tip theta - base theta), turned by -normal_angle."""
    fx, fy, _ = contact.wrench_base
    q2 = contact.tip[2] - contact.tip_base[2]
    world = np.array([math.cos(q2) * fx - math.sin(q2) * fy,
                      math.sin(q2) * fx + math.cos(q2) * fy])
    c, s = math.cos(normal_angle), math.sin(normal_angle)
    return -(c * world[0] + s * world[1]), -s * world[0] + c * world[1]


def plate_y(contact, normal_angle):
    """The tip's coordinate along the plate (world Y turned by -normal_angle), m."""
    x, y, _ = contact.tip
    return -math.sin(normal_angle) * x + math.cos(normal_angle) * y


def f10_run(friction=F10_WALL["friction"], ticks=TICKS):
    """The F10 plant touching down and settling at F10_HELD: its states."""
    wall = Wall(**{**F10_WALL, "friction": friction})
    plant = SimulatedRobot(F10_TUBE, wall.wall_x, wall.ke, F10_TOUCH,
                           servo_time_constant=F10_SERVO, dt=F10_DT, wall=wall)
    return [plant.step(F10_HELD) for _ in range(ticks)]


def test_f10_joints_settling_on_a_rough_tilted_wall_give_a_steady_force():
    states = f10_run()
    assert all(state.solver_ok and state.in_contact for state in states)
    forces = np.array([state.force for state in states])
    settled = [k for k, state in enumerate(states)
               if np.max(np.abs(state.joints - np.array(F10_HELD))) < 1e-12]
    assert len(settled) > 10
    # joints at rest: the contact does not move (was 3.8 / 14.3 mN on alternate ticks)
    assert np.max(np.abs(np.diff(forces[settled[0]:]))) < 1e-7 * forces[-1]
    # the joints creep monotonically onto the wall: no tick above the settled force
    # (was a 152 mN tick on a settled force of 14 mN)
    assert np.max(forces) <= forces[-1] * (1.0 + 1e-9)
    assert np.all(np.diff(forces) >= -1e-9)


def test_f10_settled_contact_sticks_inside_the_coulomb_cone():
    state = f10_run()[-1]
    normal, tangential = plate_force(state.contact, F10_WALL["normal_angle"])
    assert normal == pytest.approx(state.force, rel=1e-9)
    assert abs(tangential) <= F10_WALL["friction"] * normal
    assert "sticking" in state.contact.message


def test_vanishing_friction_is_the_frictionless_wall():
    rough = np.array([state.force for state in f10_run(friction=1e-9, ticks=20)])
    smooth = np.array([state.force for state in f10_run(friction=0.0, ticks=20)])
    assert np.all(smooth > 0.0)
    assert np.max(np.abs(rough - smooth)) <= 1e-6 * np.max(smooth)


def _pressed(friction, normal_angle=0.0, penetration=2e-4, ke=5.0):
    robot = Robot(inner_tube(), steps=64)
    free = robot.free_tip(*JOINTS)
    wall = Wall(free[0] - penetration, ke, friction=friction, normal_angle=normal_angle,
                reference_y=free[1])
    return robot, wall


def _drag_path():
    """q2 of a tip dragged along the wall toward +Y and back: creeping (sticks), 5 mrad a tick
    for 15 ticks (slides), then back (sticks while the friction reverses, slides back)."""
    steps = [1e-5] * 3 + [5e-4] * 15 + [-5e-4] * 15
    return np.cumsum(steps)


def test_a_tip_dragged_along_the_wall_sticks_then_slides_on_the_cone_edge():
    mu = 0.3
    robot, wall = _pressed(mu)
    exposed, _, _, free = robot.exposed(JOINTS[2])
    free_x = robot.free_tip(*JOINTS)[0]
    plant = SimulatedRobot(inner_tube(), wall.wall_x, wall.ke, JOINTS, wall=wall)
    stuck, slides = 0, set()
    for q2 in _drag_path():
        # q1 keeps the free tip's X: the same press all along
        q1 = (free_x + free[2] * math.sin(q2)) / math.cos(q2) - free[1]
        before = plate_y(plant.state.contact, 0.0)
        state = plant.step([q1, q2, JOINTS[2]])
        normal, tangential = plate_force(state.contact, 0.0)
        assert state.solver_ok and normal > 0.0
        assert abs(tangential) <= mu * normal * (1.0 + 1e-9)     # the Coulomb cone
        moved = plate_y(state.contact, 0.0) - before
        if "sliding" in state.contact.message:
            assert abs(tangential) == pytest.approx(mu * normal, rel=1e-9)
            assert tangential * moved < 0.0                      # friction opposes the slide
            slides.add(math.copysign(1.0, moved))
        else:
            assert "sticking" in state.contact.message and abs(moved) < 1e-12
            stuck += 1
    assert stuck >= 4 and slides == {-1.0, 1.0}


def _reference_contact(tube, q1, q2, wall_x, ke, anchor=None, ratio=0.0, guess=1e-3):
    """World tip and plate-frame force (F_n, F_t) of the tube on the plate X = wall_x by
    solve_bvp: stuck at Y = ``anchor`` (unknowns F_n, F_t) or sliding with F_t = ratio F_n."""
    c, s = math.cos(q2), math.sin(q2)

    def load(p):
        tangential = p[1] if anchor is not None else ratio * p[0]
        return (-c * p[0] + s * tangential, s * p[0] + c * tangential)

    def rhs(arc, state, p):
        fx, fy = load(p)
        theta, moment = state[0], state[3]
        return np.vstack((moment / tube.flexural_rigidity(arc) + tube.precurvature(arc),
                          np.cos(theta), np.sin(theta),
                          fx * np.sin(theta) - fy * np.cos(theta)))

    def bc(start, end, p):
        tip_x = (q1 + end[1]) * c - end[2] * s
        tip_y = (q1 + end[1]) * s + end[2] * c
        conditions = [start[0], start[1], start[2], end[3], tip_x - wall_x - p[0] / ke]
        if anchor is not None:
            conditions.append(tip_y - anchor)
        return np.array(conditions)

    arc = np.linspace(0.0, tube.length, 80)
    theta = np.concatenate(([0.0], np.cumsum(np.diff(arc) * tube.precurvature(arc[1:]))))
    shape = np.vstack((theta, np.concatenate(([0.0], np.cumsum(np.diff(arc) * np.cos(theta[1:])))),
                       np.concatenate(([0.0], np.cumsum(np.diff(arc) * np.sin(theta[1:])))),
                       np.zeros_like(arc)))
    params = [guess, 0.0] if anchor is not None else [guess]
    result = solve_bvp(rhs, bc, arc, shape, p=params, tol=1e-10, max_nodes=200000)
    assert result.success, result.message
    end = result.sol(tube.length)
    tip = ((q1 + end[1]) * c - end[2] * s, (q1 + end[1]) * s + end[2] * c)
    force = result.p[0], (result.p[1] if anchor is not None else ratio * result.p[0])
    return np.array(tip), np.array(force)


def test_stuck_and_sliding_contacts_match_solve_bvp():
    robot, wall = _pressed(0.3)
    touch = wall.solve(robot, JOINTS, 0.0)                    # no history: frictionless
    moved = [JOINTS[0], 1e-4, JOINTS[2]]
    stuck = wall.solve(robot, moved, 0.0, warm_start=touch)  # sticks where it touched
    assert "sticking" in stuck.message
    tip, force = _reference_contact(robot.tube.exposed(JOINTS[2]), moved[0], moved[1],
                                    wall.wall_x, wall.ke, anchor=touch.tip[1])
    assert np.max(np.abs(np.array(stuck.tip[:2]) - tip)) < 1e-9
    assert np.array(plate_force(stuck, 0.0)) == pytest.approx(force, rel=1e-6, abs=1e-9)
    sliding = wall.solve(robot, JOINTS, 0.0, slip_velocity=1e-3)
    tip, force = _reference_contact(robot.tube.exposed(JOINTS[2]), JOINTS[0], JOINTS[1],
                                    wall.wall_x, wall.ke, ratio=-0.3 * math.tanh(1e3))
    assert np.max(np.abs(np.array(sliding.tip[:2]) - tip)) < 1e-9
    assert np.array(plate_force(sliding, 0.0)) == pytest.approx(force, rel=1e-6, abs=1e-9)


def test_joints_held_on_a_rough_wall_change_nothing():
    robot, wall = _pressed(0.3, normal_angle=0.2)
    plant = SimulatedRobot(inner_tube(), wall.wall_x, wall.ke, JOINTS, wall=wall)
    plant.step([JOINTS[0], 0.02, JOINTS[2]])
    held = plant.state
    for _ in range(5):
        state = plant.step(held.joints)
        assert state.force == pytest.approx(held.force, rel=1e-9)
        assert np.allclose(state.tip[:2], held.tip[:2], rtol=0.0, atol=1e-12)
