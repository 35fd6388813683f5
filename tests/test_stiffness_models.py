"""Cartesian stiffness models of Ch. 3: Eq. (3.1), (3.4)-(3.5), (3.6)-(3.14)."""
import numpy as np
import pytest

from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import PRBModel, continuum_joint_angles, fit_prb
from ctr_estimator.stiffness import (
    ProposedModel,
    constant_stiffness,
    constant_wrench,
    enhanced_stiffness,
    jacobian_directional_derivative,
    prb_inverse_statics,
)
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError


@pytest.fixture(scope="module")
def model20():
    return fit_prb(inner_tube(), 20).model


def _toy_model(n=6, seed=4):
    rng = np.random.default_rng(seed)
    return PRBModel(inner_tube(), np.full(n, 0.027 / n), rng.uniform(0.02, 0.1, n),
                    rng.normal(0.15, 0.05, n), 0.05)


def test_directional_derivative_is_eq_3_7():
    model = _toy_model()
    direction = np.random.default_rng(0).normal(0, 0.1, model.dof)
    full = np.einsum("kij,k->ij", model.jacobian_derivative(model.rest_angles), direction)
    np.testing.assert_allclose(jacobian_directional_derivative(model, model.rest_angles,
                                                               direction), full, atol=1e-15)


def test_eq_3_11_meets_the_constraint_with_least_energy():
    model = _toy_model()
    proposed = ProposedModel(model, eta=0.5)
    dp = np.array([-2e-4, 3e-4, -0.02])
    dphi = proposed.joint_deflection(dp)
    jac_d = proposed.deformed_jacobian(dp)
    np.testing.assert_allclose(jac_d @ dphi, dp, atol=1e-15)
    energy = 0.5 * dphi @ (model.stiffness * dphi)
    # any other solution is dphi + a null-space vector and stores more energy
    null_space = np.linalg.svd(jac_d)[2][3:]
    rng = np.random.default_rng(1)
    for _ in range(20):
        other = dphi + null_space.T @ rng.normal(0, 1e-3, null_space.shape[0])
        np.testing.assert_allclose(jac_d @ other, dp, atol=1e-12)
        assert 0.5 * other @ (model.stiffness * other) > energy
    # and it is the KKT solution of Eq. (3.10)
    n = model.dof
    kkt = np.block([[np.diag(model.stiffness), jac_d.T], [jac_d, np.zeros((3, 3))]])
    np.testing.assert_allclose(np.linalg.solve(kkt, np.r_[np.zeros(n), dp])[:n], dphi,
                               atol=1e-12)


def test_proposed_equals_eq_3_12_and_batches():
    model = _toy_model()
    proposed = ProposedModel(model)
    dps = np.random.default_rng(2).normal(0, 1e-4, (5, 3))
    stiffness, dphi = proposed.solve(dps)
    wrench = np.einsum("qij,qj->qi", stiffness, dps)
    via_torque = (np.linalg.pinv(proposed.jacobian0.T) @ (model.stiffness * dphi).T).T
    np.testing.assert_allclose(wrench, via_torque, rtol=1e-9, atol=1e-15)
    for q in range(5):     # one deflection: the compiled kernel, against the batched numpy
        np.testing.assert_allclose(proposed.wrench(dps[q]), wrench[q], rtol=1e-12, atol=1e-18)
        single_stiffness, single_dphi = proposed.solve(dps[q])
        np.testing.assert_allclose(single_stiffness, stiffness[q], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(single_dphi, dphi[q], rtol=1e-12, atol=1e-18)


def test_unloaded_limits_agree():
    """At zero deflection eta drops out: proposed = (J0 K^-1 J0^T)^-1, the PRB stiffness."""
    model = _toy_model()
    jac = model.jacobian(model.rest_angles)
    exact = np.linalg.inv(jac @ np.diag(1 / model.stiffness) @ jac.T)
    proposed = ProposedModel(model).stiffness(np.zeros(3))
    np.testing.assert_allclose(jac.T @ proposed, jac.T @ exact, rtol=1e-9)
    # constant and enhanced coincide with no wrench (Remark 3.1)
    np.testing.assert_allclose(enhanced_stiffness(model, model.rest_angles, np.zeros(3)),
                               constant_stiffness(model))


def test_table_3_1_proposed_beats_constant(model20):
    """Table 3.1 set: 101 forces in [0, 10] mN x 20 angles, no moment (2020 loads), n = 20.

    Measured: proposed MAE 1.25 % (fx) and 0.73 % (fy) of the largest force; constant 66 % and
    36 % (the thesis: 1.277 / 0.873 and 25.4 / 19.0).
    """
    tube = inner_tube()
    loads = LoadGrid.from_spec((0.0, 0.01, 101), 20, (0.0, 0.0, 1)).wrenches
    _, tip, converged = continuum_joint_angles(tube, model20.segment_lengths, loads)
    assert converged.all()
    dp = tip - solve_rod(tube).tip

    def mae(estimate):
        return np.abs(estimate - loads)[:, :2].mean(0) / np.abs(loads[:, :2]).max(0) * 100

    proposed = mae(ProposedModel(model20, 0.5).wrench(dp))
    constant = mae(constant_wrench(model20, dp))
    assert proposed[0] < 1.4 and proposed[1] < 0.85
    assert np.all(constant > 20.0)


def test_prb_inverse_statics_inverts_the_forward_statics():
    model = _toy_model()
    wrench = np.array([2e-3, -4e-3, 3e-5])
    phi, ok = model.solve_statics(wrench)
    assert ok
    dp = model.tip_pose(phi) - model.rest_tip()
    estimate, stiffness, phi_hat, converged, _ = prb_inverse_statics(model, dp)
    assert converged
    np.testing.assert_allclose(estimate, wrench, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(phi_hat, phi, atol=1e-10)
    # its stiffness is the derivative of the wrench w.r.t. the deflection
    step = 1e-8
    for j in range(3):
        e = np.zeros(3)
        e[j] = step * (1.0 if j < 2 else 1.0 / 0.027)
        plus = prb_inverse_statics(model, dp + e, phi, estimate)[0]
        minus = prb_inverse_statics(model, dp - e, phi, estimate)[0]
        np.testing.assert_allclose((plus - minus) / (2 * e[j]), stiffness[:, j], rtol=1e-4)


def test_eta_is_checked():
    with pytest.raises(InputError, match="eta"):
        ProposedModel(_toy_model(), eta=float("nan"))
