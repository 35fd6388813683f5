"""Compiled hot path of the estimator: the proposed stiffness of one tip deflection.

:func:`proposed_solve` is :meth:`ctr_estimator.stiffness.ProposedModel.solve` for a single
deflection (3,), the per-tick call of the 1 kHz loop, without numpy's per-operation overhead on
3 x n arrays: Eq. (3.6)-(3.7) for J_d, then Eq. (3.11) and (3.14). The batched numpy code stays
the reference (``tests/test_stiffness_models.py`` checks the two agree).
"""
import numpy as np

from ctr_sim._kernels import njit

#: Below this |det| / (product of the diagonal) the 3 x 3 Gram matrix counts as singular: the
#: caller then takes numpy's pseudo-inverse path.
SINGULAR_GRAM = 1e-12


@njit(cache=True)
def proposed_solve(jacobian0, jacobian0_pinv, link_x, link_y, compliance, force_map, eta,
                   deflection):
    """``(stiffness (3, 3), joint_deflection (n,), ok)`` of Eq. (3.14) and (3.11).

    ``ok`` is False (and the arrays unset) when J_d K^-1 J_d^T is singular to working
    precision.
    """
    n = jacobian0.shape[1]
    dphi0 = jacobian0_pinv @ deflection
    jac_d = jacobian0.copy()
    # suffix sums of l_j (cos, sin) theta_j^0 times the cumulative dphi_0, Eq. (3.7)
    cumulative = np.cumsum(dphi0)
    suffix_x = 0.0
    suffix_y = 0.0
    for i in range(n - 1, -1, -1):
        suffix_x += link_x[i] * cumulative[i]
        suffix_y += link_y[i] * cumulative[i]
        jac_d[0, i] -= eta * suffix_x
        jac_d[1, i] -= eta * suffix_y
    gram = (jac_d * compliance) @ jac_d.T
    det = np.linalg.det(gram)
    scale = gram[0, 0] * gram[1, 1] * gram[2, 2]
    stiffness = np.empty((3, 3))
    joint_deflection = np.empty(n)
    if not abs(det) > SINGULAR_GRAM * abs(scale):
        return stiffness, joint_deflection, False
    gain = jac_d.T @ np.linalg.inv(gram)
    joint_deflection[:] = compliance * (gain @ deflection)
    stiffness[:, :] = force_map @ gain
    return stiffness, joint_deflection, True
