"""HybridController on the real plant: safety limits, anti-windup, hold, estimates, overrides."""
import math

import numpy as np
import pytest

from ctr_controller.scenario import load_scenario
from ctr_controller.trajectory import Reference
from ctr_sim.plant import SimulatedRobot
from ctr_sim.validate import InputError


@pytest.fixture(scope="module")
def soft():
    scenario = load_scenario("case1-soft-a")
    scenario.prb_model()
    return scenario


def loop(scenario, seconds, controller=None, plant=None, each=None):
    """Plant <-> controller for ``seconds``; returns the ControlSteps and plant states."""
    plant = plant or scenario.make_plant()
    controller = controller or scenario.make_controller(scenario.make_estimator())
    steps, states = [], []
    state = plant.state
    for _ in range(int(round(seconds * scenario.rate))):
        step = controller.step(state.time, state.joints, state.tracked_tip,
                               tracked_time=state.tracked_time)
        if each:
            each(controller, step)
        steps.append(step)
        state = plant.step(step.setpoint)
        states.append(state)
    return steps, states, controller


@pytest.mark.parametrize("name, ceiling", [("case1-soft-a", 1.0e-3), ("case1-hard", 0.5e-3)])
def test_force_ceiling_is_never_commanded_past(name, ceiling):
    scenario = load_scenario(name).with_changes(
        safety={"force_ceiling": ceiling},
        reference={"force": {"type": "exponential", "start": 2e-5, "final": 20e-3,
                             "time_constant": 0.2}})
    steps, states, _ = loop(scenario, 0.9 if name == "case1-soft-a" else 0.6)
    commanded = np.array([s.commanded_force for s in steps])
    assert commanded.max() <= ceiling * (1 + 1e-12)
    assert max(s.desired_force for s in steps) <= ceiling
    assert any("force_ceiling" in s.active_limits for s in steps)
    true_force = np.array([s.force for s in states])
    assert true_force.max() > 0.95 * ceiling            # it did press up to the ceiling
    assert true_force.max() < ceiling * 1.02            # and no further (estimate ~0.2 % off)


def test_tip_speed_limit_binds_and_freezes_the_integrators(soft):
    scenario = soft.with_changes(reference={"position": {"type": "constant", "value": 5e-4}})
    integrals = []
    steps, states, controller = loop(
        scenario, 0.5, each=lambda c, s: integrals.append(c.law.position_integral[1]))
    speeds = np.array([np.hypot(*s.task_velocity) for s in steps])
    assert speeds.max() <= scenario.safety.tip_speed * (1 + 1e-12)
    bound = np.array(["tip_speed" in s.active_limits for s in steps])
    assert bound.sum() > 100
    # while bound the tangential integrator does not move (it was zero in the approach)
    frozen = np.array(integrals)[bound]
    assert np.ptp(frozen) == 0.0
    # the tip really moved at the limit: 0.5 mm needs > 1 s at 500 um/s
    y = np.array([s.tip[1] for s in states])
    assert np.max(np.abs(np.diff(y))) <= scenario.safety.tip_speed * 1e-3 * 1.05


def test_joint_limit_saturates_without_windup(soft):
    q1 = soft.initial_joints[0]
    scenario = soft.with_changes(joints={"limits": [[0.0, q1 + 0.3e-3], [-1.0, 0.5],
                                                    [0.010, 0.027]]})
    integrals = []
    steps, states, controller = loop(
        scenario, 2.5, each=lambda c, s: integrals.append(c.law.force_integral[0]))
    bound = np.array(["joint_q1" in s.active_limits for s in steps])
    assert bound.any()
    assert max(s.setpoint[0] for s in steps) <= q1 + 0.3e-3
    assert max(s.joints[0] for s in states) <= q1 + 0.3e-3 + 1e-15
    # the force integrator stops while the joint is at its stop
    first = int(np.argmax(bound))
    held = np.array(integrals)[first:][bound[first:]]
    assert np.ptp(held) < 1e-12 + 1e-6 * np.max(np.abs(held))
    assert all(s.saturated for s, b in zip(steps, bound) if b)


def test_hold_returns_the_last_setpoint_and_freezes(soft):
    steps, states, controller = loop(soft, 0.3)
    integrals = (controller.law.force_integral, controller.law.position_integral)
    held = controller.hold("stale_input", time=0.31)
    np.testing.assert_array_equal(held.setpoint, steps[-1].setpoint)
    assert held.phase == "hold" and held.active_limits == ["stale_input"] and held.saturated
    assert (controller.law.force_integral, controller.law.position_integral) == integrals
    assert math.isfinite(held.estimated_force) and held.in_contact


def test_bad_input_holds_instead_of_raising(soft):
    controller = soft.make_controller(soft.make_estimator())
    step = controller.step(0.0, [np.nan, 0.0, 0.02], [0.03, 0.0, 0.0])
    assert step.active_limits == ["bad_input"]
    np.testing.assert_array_equal(step.setpoint, soft.initial_joints)
    step = controller.step(0.0, soft.initial_joints, [0.03, np.inf, 0.0])
    assert step.active_limits == ["bad_input"]


def test_precomputed_estimate_gives_bit_identical_setpoints(soft):
    """The graph's estimator node and the controller's own estimate must agree exactly."""
    plant = soft.make_plant()
    own = soft.make_controller(soft.make_estimator())
    given = soft.make_controller(soft.make_estimator())
    node_estimator = soft.make_estimator()
    previous = None
    state = plant.state
    for _ in range(300):
        mine = own.step(state.time, state.joints, state.tracked_tip)
        estimate = node_estimator.estimate(mine.tip_base, state.joints[2], warm_start=previous)
        previous = estimate
        theirs = given.step(state.time, state.joints, state.tracked_tip, estimate=estimate)
        assert np.array_equal(mine.setpoint, theirs.setpoint)
        state = plant.step(mine.setpoint)
    assert mine.in_contact


def test_reference_override_is_tracked_and_checked(soft):
    controller = soft.make_controller(soft.make_estimator())
    steps, states, _ = loop(soft, 0.3, controller=controller)
    y0 = states[-1].tip[1]
    controller.set_reference_override({"desired_force": 1.5e-3, "desired_force_rate": 0.0,
                                       "desired_position": y0 + 20e-6,
                                       "desired_velocity": 0.0})
    plant_steps, plant_states, _ = loop(soft, 1.0, controller=controller,
                                        plant=_plant_at(soft, steps))
    assert plant_steps[-1].desired_force == 1.5e-3
    assert abs(plant_states[-1].force - 1.5e-3) < 10e-6
    assert abs(plant_states[-1].tip[1] - (y0 + 20e-6)) < 0.05e-6
    with pytest.raises(InputError, match="desired_force"):
        controller.set_reference_override(Reference(-1e-3, 0.0, 0.0, 0.0))
    with pytest.raises(InputError, match="desired_position"):
        controller.set_reference_override({"desired_force": 1e-3, "desired_force_rate": 0.0,
                                           "desired_position": math.nan,
                                           "desired_velocity": 0.0})
    with pytest.raises(InputError, match="force ceiling"):
        controller.set_reference_override(Reference(8e-3, 0.0, 0.0, 0.0))
    controller.set_reference_override(None)
    assert controller.override is None


def _plant_at(scenario, steps):
    """A plant replayed through ``steps`` (same setpoints, so the same state as the run)."""
    plant = scenario.make_plant()
    for step in steps:
        plant.step(step.setpoint)
    return plant


def test_architecture_switch_at_run_time(soft):
    controller = soft.make_controller(soft.make_estimator())
    steps, states, _ = loop(soft, 0.4, controller=controller)
    controller.set_architecture("external_loop")
    assert controller.architecture == "external_loop"
    more, more_states, _ = loop(soft, 0.4, controller=controller, plant=_plant_at(soft, steps))
    errors = [abs(s.desired_force - p.force) for s, p in zip(more[1:], more_states)]
    assert max(errors) < 20e-6                     # bumpless: no jump in force
    with pytest.raises(InputError, match="architecture"):
        controller.set_architecture("admittance")


def test_tracker_latency_pairs_the_pose_with_its_joints(soft):
    """With 3 ms latency, pairing the delayed pose with the joints of its stamp keeps the
    force estimate right; pairing it with the current joints does not."""
    scenario = soft.with_changes(tracker={"latency": 3e-3})
    steps, states, _ = loop(scenario, 1.0)
    paired = max(abs(s.estimated_force - p.force) for s, p in zip(steps[300:], states[299:]))
    plant = scenario.make_plant()
    controller = scenario.make_controller(scenario.make_estimator())
    state, unpaired = plant.state, 0.0
    for k in range(1000):
        step = controller.step(state.time, state.joints, state.tracked_tip)
        previous_force = state.force
        state = plant.step(step.setpoint)
        if k >= 300:
            unpaired = max(unpaired, abs(step.estimated_force - previous_force))
    assert paired < 30e-6
    assert unpaired > 3 * paired


def test_a_pose_whose_tick_has_no_joint_reading_is_held_not_misread(soft):
    """On the graph a joint reading can be lost (the controller node steps on the ticks it
    answers and reads the others it receives): a delayed pose of such a tick is held rather
    than read with a neighbouring tick's joints; the next pose of a read tick steps again."""
    scenario = soft.with_changes(tracker={"latency": 3e-3})
    plant = scenario.make_plant()
    controller = scenario.make_controller(scenario.make_estimator())
    states = [plant.state]
    for _ in range(400):
        step = controller.step(states[-1].time, states[-1].joints, states[-1].tracked_tip,
                               tracked_time=states[-1].tracked_time)
        states.append(plant.step(step.setpoint))
    assert step.phase == "contact"
    readings = controller.joint_readings.readings
    for lost in states[-4:-2]:        # the ticks of the next two delayed poses
        readings.remove(next(entry for entry in readings if entry[0] == lost.time))
    state = states[-1]
    for _ in range(2):
        step = controller.step(state.time, state.joints, state.tracked_tip,
                               tracked_time=state.tracked_time)
        assert step.phase == "hold" and step.active_limits == ["unpaired"]
        np.testing.assert_array_equal(step.setpoint, state.joints)
        state = plant.step(step.setpoint)
    assert state.tracked_time == states[-2].time
    step = controller.step(state.time, state.joints, state.tracked_tip,
                           tracked_time=state.tracked_time)
    assert step.phase == "contact"
    assert step.estimated_force == pytest.approx(states[-2].force, abs=30e-6)


def test_above_the_ceiling_it_backs_off_at_the_speed_limit():
    """Starting pressed in past the ceiling (a disturbance): retract, never faster than allowed."""
    scenario = load_scenario("case1-hard")
    # a scenario may not start inside the wall: the disturbance is the plant's alone
    plant = SimulatedRobot(scenario.tube, scenario.wall_x - 12e-6, scenario.ke,
                           scenario.initial_joints,
                           servo_time_constant=scenario.servo_time_constant,
                           joint_limits=scenario.joint_limits, dt=1.0 / scenario.rate)
    steps, states, _ = loop(scenario, 0.1, plant=plant)
    assert steps[0].estimated_force > 10e-3 > scenario.safety.force_ceiling
    speeds = np.array([np.hypot(*s.task_velocity) for s in steps])
    assert speeds.max() <= scenario.safety.tip_speed * (1 + 1e-12)
    above = [s for s in steps if s.estimated_force > scenario.safety.force_ceiling]
    assert 3 <= len(above) < 30
    assert "force_ceiling" in above[0].active_limits
    for step in above:      # the ceiling or the force loop itself: back off at full speed
        assert {"force_ceiling", "tip_speed"} & set(step.active_limits)
        assert step.commanded_force < step.estimated_force
        assert step.task_velocity[0] < -0.9 * scenario.safety.tip_speed
        assert np.hypot(*step.task_velocity) == pytest.approx(scenario.safety.tip_speed)
    below = steps[len(above) + 5:]
    assert max(s.commanded_force for s in below) <= scenario.safety.force_ceiling
    assert max(p.force for p in states[len(above) + 5:]) < scenario.safety.force_ceiling


def test_a_joint_stopped_at_its_limit_leaves_the_others_the_whole_motion():
    """Eq. (4.11) inside the limits: when the pseudo-inverse drives one joint of a redundant
    robot past its limit, the others are solved again so that the tip still moves as asked;
    clipping that joint alone would move the tip elsewhere (here into the wall). With fewer
    free joints than task directions they stay."""
    import numpy as np

    from ctr_controller.laws import weighted_pseudo_inverse
    from ctr_controller.safety import clip_joints, increment_within_limits

    jacobian = np.array([[0.2, 0.1, 1.0], [1.0, 0.3, 0.5]])     # rows: tip x (wall), tip y
    velocity, dt = np.array([-4e-4, 0.0]), 1e-3                  # back off the wall
    setpoint = np.array([0.015, -0.3, 0.0116])
    limits = np.array([[0.0, 0.03], [-1.0, 0.5], [0.0116, 0.027]])  # q3 at its shortest
    inverse, _ = weighted_pseudo_inverse(jacobian, [1.0, 1.0, 1.0])
    clipped, bound = clip_joints(setpoint + inverse @ velocity * dt, limits)
    assert bound == ["joint_q3"] and (jacobian @ (clipped - setpoint))[0] > 0.0  # into the wall
    moved, bound, condition = increment_within_limits(
        jacobian, velocity, dt, setpoint, [0, 1, 2], [1.0, 1.0, 1.0], limits, 1e12)
    assert bound == ["joint_q3"] and condition < 1e12 and moved[2] == limits[2, 0]
    np.testing.assert_allclose(jacobian @ (moved - setpoint), velocity * dt, rtol=1e-9, atol=1e-15)
    free = increment_within_limits(jacobian[:, :2], velocity, dt, setpoint[:2] * 0 + [0.03, 0.0],
                                   [0, 1], [1.0, 1.0], limits[:2], 1e12)
    assert free[1] == ["joint_q1"] and free[0][0] == 0.03 and free[0][1] == 0.0   # q2 stays
    inside, bound, _ = increment_within_limits(jacobian, -velocity, dt, setpoint, [0, 1, 2],
                                               [1.0, 1.0, 1.0], limits, 1e12)
    assert bound == [] and np.array_equal(inside, setpoint + inverse @ -velocity * dt)


def test_a_stopped_joints_partial_move_into_the_wall_past_the_ceiling_is_dropped():
    """Case 2 (q2, q3): a tangential motion needs q3 forward and q2 back; q3 stops at its limit
    part-way and, with one joint left for two task directions, q2 stays, so q3's share alone
    moves the tip into the wall. Near the ceiling that move is dropped for no move; with room
    under the ceiling, or where it eases the force, it stays."""
    import numpy as np

    from ctr_controller.safety import (
        commanded_force,
        increment_within_limits,
        keep_partial_move,
        wall_force_gains,
    )

    jacobian = np.array([[0.2, 0.1, 1.0], [1.0, 0.3, 0.5]])     # rows: tip x (wall), tip y
    velocity, dt = np.array([0.0, -4e-4]), 1e-3                  # along the wall only
    setpoint = np.array([0.015, -0.3, 0.027 - 5e-8])
    limits = np.array([[0.0, 0.03], [-1.0, 0.5], [0.0116, 0.027]])  # q3 just short of its longest
    moved, bound, _ = increment_within_limits(jacobian, velocity, dt, setpoint, [1, 2],
                                              [1.0, 1.0], limits, 1e12)
    assert bound == ["joint_q3"] and moved[1] == setpoint[1] and moved[2] == limits[2, 1]
    motion = jacobian @ (moved - setpoint) / dt
    assert motion[0] > 0.0                                          # into the wall
    gains, ceiling = wall_force_gains(np.diag([1e-3, 1e-3])), 5e-3  # 1000 N/m
    near = ceiling - 1e-5
    assert commanded_force(near, velocity, gains, dt) <= ceiling    # the motion asked is safe
    assert commanded_force(near, motion, gains, dt) > ceiling       # q3's share alone is not
    held, force = keep_partial_move(jacobian, setpoint, moved, near, gains, ceiling, dt)
    assert np.array_equal(held, setpoint) and held is not setpoint and force == near
    room = ceiling - 1e-3
    kept, force = keep_partial_move(jacobian, setpoint, moved, room, gains, ceiling, dt)
    assert kept is moved and force == pytest.approx(room + 1e3 * dt * motion[0], rel=1e-12)
    backing = setpoint + (moved - setpoint) * [1.0, 1.0, -1.0]      # the share away from it
    kept, force = keep_partial_move(jacobian, setpoint, backing, ceiling + 1e-3, gains,
                                    ceiling, dt)
    assert kept is backing and force < ceiling + 1e-3
