"""The force-only reading of Eq. (3.1) and (3.4): 2 x n position Jacobian, 2 x 2 force block."""
import numpy as np

from ctr_estimator.prb import PRBModel
from ctr_estimator.stiffness import (
    constant_stiffness,
    constant_wrench,
    enhanced_stiffness,
    enhanced_wrench,
)
from ctr_sim.tube import inner_tube


def _toy_model(n=6, seed=4, uniform=False):
    rng = np.random.default_rng(seed)
    stiffness = np.full(n, 0.05) if uniform else rng.uniform(0.02, 0.1, n)
    return PRBModel(inner_tube(), np.full(n, 0.027 / n), stiffness,
                    rng.normal(0.15, 0.05, n), 0.05)


def test_force_only_constant_stiffness_is_eq_3_1_on_the_position_rows():
    model = _toy_model()
    jac = model.jacobian(model.rest_angles)[:2]
    reference = np.linalg.pinv(jac.T) @ np.diag(model.stiffness) @ np.linalg.pinv(jac)
    stiffness = constant_stiffness(model, force_only=True)
    assert stiffness.shape == (2, 2)
    np.testing.assert_allclose(stiffness, reference, rtol=1e-10)
    # not the top-left block of the 3 x 3 reading
    assert not np.allclose(stiffness, constant_stiffness(model)[:2, :2], rtol=1e-3)


def test_force_only_constant_wrench_recovers_a_small_tip_force():
    """Uniform k: (J_p^T)^+ K J_p^+ = (J_p K^-1 J_p^T)^-1, the PRB's linear force stiffness."""
    model = _toy_model(uniform=True)
    force = np.array([3e-5, -2e-5, 0.0])
    phi, converged = model.solve_statics(force)
    assert converged
    deflection = model.tip_pose(phi) - model.rest_tip()
    estimate = constant_wrench(model, deflection, force_only=True)
    assert estimate.shape == (3,) and estimate[2] == 0.0
    np.testing.assert_allclose(estimate[:2], force[:2], rtol=2e-2)


def test_force_only_enhanced_stiffness_options():
    model = _toy_model()
    rng = np.random.default_rng(1)
    phi = model.rest_angles + rng.normal(0.0, 0.05, model.dof)
    wrench = np.array([2e-3, -1e-3, 0.0])
    joint = np.diag(model.stiffness) - model.geometric_stiffness(phi, wrench)
    for rest, angles in ((False, phi), (True, model.rest_angles)):
        jac = model.jacobian(angles)[:2]
        reference = np.linalg.pinv(jac.T) @ joint @ np.linalg.pinv(jac)
        np.testing.assert_allclose(enhanced_stiffness(model, phi, wrench, force_only=True,
                                                      rest_jacobian=rest), reference, rtol=1e-9)
    # no load at the rest configuration: enhanced = constant (Remark 3.1)
    np.testing.assert_allclose(enhanced_stiffness(model, model.rest_angles, np.zeros(3),
                                                  force_only=True),
                               constant_stiffness(model, force_only=True), rtol=1e-12)
    deflections = rng.normal(0.0, 1e-4, (4, 3))
    batch = enhanced_wrench(model, np.tile(phi, (4, 1)), np.tile(wrench, (4, 1)), deflections,
                            force_only=True)
    assert batch.shape == (4, 3) and np.all(batch[:, 2] == 0.0)
