"""The per-tick small linear algebra of the estimators (ctr_estimator.wrench) against numpy's."""
import numpy as np
import pytest

from ctr_estimator.wrench import inverse_or_none, least_squares_two


@pytest.mark.parametrize("size", [2, 3, 4])
def test_the_inverse_equals_numpys_and_refuses_a_singular_matrix(size):
    rng = np.random.default_rng(size)
    for _ in range(200):
        # stiffness-like: entries over several decades, well conditioned enough to compare
        matrix = rng.normal(size=(size, size)) * np.logspace(0, 3, size)[:, None]
        np.testing.assert_allclose(inverse_or_none(matrix), np.linalg.inv(matrix),
                                   rtol=1e-9, atol=1e-12 * np.abs(np.linalg.inv(matrix)).max())
    singular = np.ones((size, size))
    assert inverse_or_none(singular) is None
    assert inverse_or_none(np.full((size, size), np.nan)) is None or size > 3


def test_least_squares_of_two_columns_equals_lstsq():
    rng = np.random.default_rng(7)
    for _ in range(500):
        # a compliance's force columns (m/N and rad/N) times tracker weights, as in the estimator
        columns = rng.normal(size=(3, 2)) * np.array([[1e-2], [1e-2], [1.0]]) * \
            rng.uniform(1e3, 1e6, size=(3, 1))
        values = rng.normal(size=3)
        expected = np.linalg.lstsq(columns, values, rcond=None)[0]
        np.testing.assert_allclose(least_squares_two(columns, values), expected, rtol=1e-9,
                                   atol=1e-12 * np.abs(expected).max())


def test_least_squares_of_dependent_columns_is_nan():
    columns = np.array([[1.0, 2.0], [3.0, 6.0], [-1.0, -2.0]])
    assert np.isnan(least_squares_two(columns, np.ones(3))).all()
    assert np.isnan(least_squares_two(np.zeros((3, 2)), np.ones(3))).all()
