"""Control laws of Eq. (4.5)-(4.11) on a linear spring plant with known closed-loop answers."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ctr_controller.environment import EnvironmentEstimator
from ctr_controller.laws import (
    ARCHITECTURES,
    Gains,
    IndirectHybridLaw,
    TaskInputs,
    architecture,
    resultant_compliance,
    weighted_pseudo_inverse,
)
from ctr_sim.validate import InputError

OMEGA = 50.0   # rad/s: both poles of Eq. (4.9) at -50 (critically damped)
GAINS = Gains(force_kp=2 * OMEGA, force_ki=OMEGA**2, position_kp=2 * OMEGA,
              position_ki=OMEGA**2, normal_kp=10.0)


class LinearSpringPlant:
    """Free tip p = A q; robot compliance C (2x2); frictionless wall X_w on a spring k_e.

    In contact the tip sits on the wall: f = (p_X - X_w) / (C_XX + 1/k_e) and the tip is
    displaced by the force on it, (-f, 0): tip = p - C[:, 0] f. That is the model Eq. (4.5)-
    (4.6) assume, so with exact K_r^-1 and J the closed loop follows Eq. (4.9) exactly in the
    limit dt -> 0.
    """

    def __init__(self, jacobian, compliance, wall_x, ke):
        self.jacobian = np.asarray(jacobian, float)
        self.compliance = np.asarray(compliance, float)
        self.wall_x, self.ke = wall_x, ke
        self.q = np.zeros(2)

    def force(self):
        free = self.jacobian @ self.q
        return max(0.0, (free[0] - self.wall_x) / (self.compliance[0, 0] + 1.0 / self.ke))

    def tip(self):
        return self.jacobian @ self.q - self.compliance[:, 0] * self.force()


def closed_loop(plant, law, reference, duration, dt, *, model_compliance=None,
                normal_reference=None, velocity_limit=None, anti_windup=True,
                force_bias=(0.0, 0.0)):
    """Run law + plant; reference(t) -> (f_d, f_d', y_d, y_d'). Returns time, force, tip."""
    model = plant.compliance if model_compliance is None else model_compliance
    inverse = np.linalg.inv(plant.jacobian)
    times = np.arange(int(round(duration / dt))) * dt
    forces, tips = [], []
    for t in times:
        force, tip = plant.force(), plant.tip()
        forces.append(force)
        tips.append(tip)
        f_d, _, y_d, _ = reference(t)
        _, f_rate, _, y_rate = reference(t + 0.5 * dt)
        x_ref = plant.wall_x + f_d / plant.ke if normal_reference is None else normal_reference
        command = law.command(TaskInputs(
            force=np.array([force, 0.0]) + force_bias, position=tip, desired_force=f_d,
            desired_force_rate=f_rate, desired_position=y_d, desired_velocity=y_rate,
            normal_reference=x_ref, compliance=resultant_compliance(model, 1.0 / plant.ke),
            dt=dt))
        velocity = command.velocity
        saturated = False
        if velocity_limit is not None and np.hypot(*velocity) > velocity_limit:
            velocity = velocity * velocity_limit / np.hypot(*velocity)
            saturated = True
        law.commit(dt, integrate=not (saturated and anti_windup))
        plant.q = plant.q + inverse @ velocity * dt          # Eq. (4.11)
    return times, np.array(forces), np.array(tips)


def eq_4_9(kp, ki, e0, times, lead=1.0):
    """lead e'' + kp e' + ki e = 0, e(0) = e0, e'(0) = -kp e0 / lead (integral starts at 0)."""
    solution = solve_ivp(lambda t, y: [y[1], -(kp * y[1] + ki * y[0]) / lead],
                         (0.0, times[-1]), [e0, -kp * e0 / lead], t_eval=times, rtol=1e-10,
                         atol=1e-14)
    return solution.y[0]


def make_plant(coupling=-0.0046, ke=5.0):
    jacobian = [[0.955, 0.0015], [-0.296, 0.029]]        # case-1 columns (q1, q2) of the CTR
    compliance = [[0.0009, coupling], [coupling, 0.028]]
    plant = LinearSpringPlant(jacobian, compliance, wall_x=0.0, ke=ke)
    # start in contact at 1 mN, tip Y at 0
    plant.q = np.linalg.solve(plant.jacobian, [1e-3 * (0.0009 + 1 / ke), coupling * 1e-3])
    return plant


def constant(f_d, y_d):
    return lambda t: (f_d, 0.0, y_d, 0.0)


def contact_law(name="hybrid", gains=GAINS, tip_x=0.0):
    law = IndirectHybridLaw(gains, architecture(name))
    law.reset(tip_x)
    return law


@pytest.mark.parametrize("kp, ki", [(2 * OMEGA, OMEGA**2), (40.0, 2500.0)])
def test_force_error_decays_as_eq_4_9(kp, ki):
    plant = make_plant()
    gains = Gains(force_kp=kp, force_ki=ki, position_kp=100.0, position_ki=2500.0)
    dt = 1e-4
    times, force, _ = closed_loop(plant, contact_law(gains=gains), constant(2e-3, 0.0), 0.3, dt)
    error = 2e-3 - force
    expected = eq_4_9(kp, ki, error[0], times)
    assert error[0] == pytest.approx(1e-3, rel=1e-9)
    assert np.max(np.abs(error - expected)) < 0.01 * error[0]
    assert abs(error[-1]) < 1e-3 * error[0]


def test_force_loop_gain_scales_with_stiffness_mismatch():
    """With K_r^-1 under-estimated by g, the loop gain is g: e'' + g kp e' + g ki e = 0."""
    plant = make_plant()
    g = 0.5
    model = plant.compliance.copy()
    model_total = (plant.compliance[0, 0] + 1 / plant.ke) * g
    model[0, 0] = model_total - 1 / plant.ke      # resultant_compliance adds 1/k_e back
    times, force, _ = closed_loop(plant, contact_law(), constant(2e-3, 0.0), 0.3, 1e-4,
                                  model_compliance=model)
    error = 2e-3 - force
    expected = eq_4_9(g * GAINS.force_kp, g * GAINS.force_ki, error[0], times)
    assert np.max(np.abs(error - expected)) < 0.01 * error[0]
    # and it is not the exact-model response
    exact = eq_4_9(GAINS.force_kp, GAINS.force_ki, error[0], times)
    assert np.max(np.abs(error - exact)) > 0.05 * error[0]


def test_force_derivative_term_slows_the_loop_as_predicted():
    """With K_d the force error follows (1 + K_d) e'' + K_p e' + K_i e = 0."""
    plant = make_plant()
    gains = Gains(force_kp=100.0, force_ki=2500.0, force_kd=0.5, position_kp=100.0,
                  position_ki=2500.0)
    times, force, _ = closed_loop(plant, contact_law(gains=gains), constant(2e-3, 0.0), 0.3,
                                  1e-4)
    error = 2e-3 - force
    # the derivative acts from the second tick (no previous error on the first)
    expected = eq_4_9(100.0, 2500.0, error[1], times[1:] - times[1], lead=1.5)
    assert np.max(np.abs(error[1:] - expected)) < 0.02 * error[0]


def test_position_error_decays_as_eq_4_9():
    plant = make_plant()
    times, _, tip = closed_loop(plant, contact_law(), constant(1e-3, 50e-6), 0.3, 1e-4)
    error = 50e-6 - tip[:, 1]
    expected = eq_4_9(GAINS.position_kp, GAINS.position_ki, error[0], times)
    assert np.max(np.abs(error - expected)) < 0.01 * error[0]


def test_feed_forward_tracks_moving_references():
    """Exponential force and cosine position with the feed-forward: the error stays tiny."""
    def reference(t):
        decay = math.exp(-t / 0.5)
        omega = 2 * math.pi / 2.0
        return (1e-3 + 2e-3 * (1 - decay), 2e-3 * decay / 0.5,
                1e-4 * (1 - math.cos(omega * t)), 1e-4 * omega * math.sin(omega * t))

    plant = make_plant()
    times, force, tip = closed_loop(plant, contact_law(), reference, 2.0, 1e-3)
    desired = np.array([reference(t) for t in times])
    assert np.max(np.abs(desired[:, 0] - force)) < 1e-9           # of 3 mN
    assert np.max(np.abs(desired[:, 2] - tip[:, 1])) < 1e-11      # of 200 um
    # without feed-forward the same gains lag visibly
    plant = make_plant()
    no_ff = lambda t: (reference(t)[0], 0.0, reference(t)[2], 0.0)   # noqa: E731
    times, force, tip = closed_loop(plant, contact_law(), no_ff, 2.0, 1e-3)
    assert np.max(np.abs(desired[:, 2] - tip[:, 1])) > 1e-7


def test_compliance_coupling_decouples_force_from_tangential_position():
    """K_r^-1's off-diagonal cancels the tangential slip a force change causes (Eq. 4.5)."""
    plant = make_plant(coupling=-0.0046)
    _, _, tip = closed_loop(plant, contact_law(), constant(3e-3, 0.0), 0.3, 1e-4)
    coupled = np.max(np.abs(tip[:, 1]))
    plant = make_plant(coupling=-0.0046)
    diagonal = np.diag(np.diag(plant.compliance))
    _, _, tip = closed_loop(plant, contact_law(), constant(3e-3, 0.0), 0.3, 1e-4,
                            model_compliance=diagonal)
    uncoupled = np.max(np.abs(tip[:, 1]))
    assert coupled < 1e-12
    assert uncoupled > 1e-7        # the slip the position loop has to fight without it


@pytest.mark.parametrize("name", sorted(ARCHITECTURES))
def test_every_architecture_regulates_force_and_position(name):
    plant = make_plant()
    law = contact_law(name, tip_x=plant.tip()[0])
    _, force, tip = closed_loop(plant, law, constant(2.5e-3, 30e-6), 1.5, 1e-3)
    assert abs(force[-1] - 2.5e-3) < 1e-9
    # parallel has no position integrator (force prevails), so it keeps a small Y offset
    # only if the force loop pushes tangentially; with an exact estimate it does not
    assert abs(tip[-1, 1] - 30e-6) < (1e-9 if name != "parallel" else 1e-8)


@pytest.mark.parametrize("name", ["partial_hybrid", "parallel"])
def test_force_prevails_over_a_wrong_normal_position_reference(name):
    """A normal X reference 20 um off: the force still converges (Fig. 4.8-4.9 design)."""
    plant = make_plant()
    x_ref = plant.wall_x + 2.5e-3 / plant.ke + 20e-6
    _, force, tip = closed_loop(plant, contact_law(name), constant(2.5e-3, 0.0), 3.0, 1e-3,
                                normal_reference=x_ref)
    assert abs(force[-1] - 2.5e-3) < 1e-8
    assert abs(tip[-1, 0] - (plant.wall_x + 2.5e-3 / plant.ke)) < 1e-9   # X follows force


def test_parallel_acts_on_tangential_force_error_and_hybrid_does_not():
    """A tangential force estimate moves the tip only when no selection matrix is used."""
    drift = {}
    for name in ("hybrid", "parallel"):
        plant = make_plant()
        _, _, tip = closed_loop(plant, contact_law(name), constant(1e-3, 0.0), 0.5, 1e-3,
                                force_bias=(0.0, 5e-6))
        drift[name] = abs(tip[-1, 1])
    assert drift["hybrid"] < 1e-12
    assert drift["parallel"] > 1e-8


def test_anti_windup_keeps_the_integrator_and_the_overshoot_small():
    overshoot, integral = {}, {}
    for anti_windup in (True, False):
        plant = make_plant()
        law = contact_law()
        _, _, tip = closed_loop(plant, law, constant(1e-3, 200e-6), 1.0, 1e-3,
                                velocity_limit=1e-3, anti_windup=anti_windup)
        overshoot[anti_windup] = np.max(tip[:, 1]) - 200e-6
        integral[anti_windup] = law.position_integral[1]
    # 0.2 s at the speed limit: a wound-up integrator overshoots by tens of um
    assert overshoot[False] > 20e-6
    assert overshoot[True] < 0.1 * overshoot[False]
    assert overshoot[True] < 2e-6


def test_commit_without_integration_freezes_every_integrator():
    law = contact_law()
    inputs = TaskInputs(np.array([1e-3, 0.0]), np.array([0.0, 0.0]), 2e-3, 0.0, 1e-5, 0.0, 0.0,
                        np.eye(2) * 0.2, 1e-3)
    law.command(inputs)
    law.commit(1e-3, integrate=True)
    before = (law.force_integral, law.position_integral)
    assert before[0][0] == pytest.approx(1e-6) and before[1][1] == pytest.approx(1e-8)
    for _ in range(10):
        law.command(inputs)
        law.commit(1e-3, integrate=False)
    assert (law.force_integral, law.position_integral) == before


def test_approach_drops_the_force_loop_and_the_normal_position_loop():
    law = contact_law("partial_hybrid")
    command = law.command(TaskInputs(np.zeros(2), np.array([0.0, 0.0]), 2e-3, 1e-3, 10e-6,
                                     0.0, 1e-3, np.eye(2) * 0.2, 1e-3), force_active=False)
    assert command.velocity[0] == 0.0
    assert command.velocity[1] == pytest.approx(GAINS.position_kp * 10e-6)


def test_resultant_compliance_is_springs_in_series():
    compliance = resultant_compliance([[0.01, 0.002], [0.002, 0.03]], 1.0 / 5.0)
    assert compliance[0, 0] == pytest.approx(0.01 + 0.2)
    assert 1.0 / compliance[0, 0] == pytest.approx(1.0 / (1 / 100.0 + 1 / 5.0))
    assert compliance[0, 1] == compliance[1, 0] == 0.002 and compliance[1, 1] == 0.03


def test_weighted_pseudo_inverse_square_and_redundant():
    square = np.array([[0.955, 0.0015], [-0.296, 0.029]])
    inverse, _ = weighted_pseudo_inverse(square, [1.0, 7.0])
    np.testing.assert_allclose(inverse, np.linalg.inv(square), rtol=1e-9)
    _, condition = weighted_pseudo_inverse(square)
    assert condition == pytest.approx(np.linalg.cond(square)**2, rel=1e-9)

    redundant = np.array([[0.955, 0.0015, 0.90], [-0.296, 0.029, 0.43]])
    weights = np.array([1.0, 1e-3, 10.0])
    inverse, _ = weighted_pseudo_inverse(redundant, weights)
    np.testing.assert_allclose(redundant @ inverse, np.eye(2), atol=1e-12)
    # least weighted norm: the plain pseudo-inverse of the scaled problem J W^-1/2
    root = 1.0 / np.sqrt(weights)
    expected = root[:, None] * np.linalg.pinv(redundant * root)
    np.testing.assert_allclose(inverse, expected, rtol=1e-9, atol=1e-12)

    singular = np.array([[1.0, 2.0], [2.0, 4.0]])
    inverse, condition = weighted_pseudo_inverse(singular)
    assert condition == math.inf


def test_architecture_and_gain_validation():
    with pytest.raises(InputError, match="architecture"):
        architecture("impedance")
    with pytest.raises(InputError, match="gains.force_ki"):
        Gains(force_kp=1.0, force_ki=-1.0, position_kp=1.0, position_ki=1.0)


@pytest.mark.parametrize("guess_factor", [10.0, 0.1])
def test_environment_rls_finds_ke_from_a_guess_ten_times_off(guess_factor):
    rng = np.random.default_rng(3)
    ke, wall = 5.0, 0.029
    estimator = EnvironmentEstimator(ke * guess_factor)
    forces = np.linspace(2e-5, 3e-3, 400)
    for force in forces:
        tip_x = wall + force / ke + rng.normal(0.0, 0.2e-6)
        estimator.update(tip_x, force + rng.normal(0.0, 0.5e-6))
    assert estimator.stiffness == pytest.approx(ke, rel=0.01)
    assert estimator.surface == pytest.approx(wall, abs=1e-6)
    assert estimator.surface_position(1e-3) == pytest.approx(wall + 1e-3 / ke, abs=1e-6)


def test_environment_known_ke_stays_fixed_and_held_force_adds_nothing():
    estimator = EnvironmentEstimator(5.0, known=True)
    estimator.update(0.03, 1e-3)
    for _ in range(50):
        estimator.update(0.0301, 1e-3 + 1e-7)          # below force_step: ignored
    assert estimator.samples == 0
    estimator.update(0.031, 2e-3)
    assert estimator.stiffness == 5.0
    assert estimator.samples == 1
    with pytest.raises(InputError, match="ke"):
        EnvironmentEstimator(0.0)
