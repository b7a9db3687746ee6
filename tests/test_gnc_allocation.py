"""RCS allocation: bounded simplex (the default) and facet (precomputed simplex bases) against HiGHS."""

import numpy as np
import pytest

from atlas_core.rcs_geometry import nominal_matrix
from atlas_gnc.allocation import FacetAllocator, SimplexAllocator, linprog_alloc

U_MAX = 220.0


@pytest.fixture(scope="module")
def B():
    return nominal_matrix((1.35, 0.0, 0.0))


@pytest.fixture(scope="module", params=["simplex", "facet"])
def fa(B, request):
    return SimplexAllocator(B, U_MAX) if request.param == "simplex" else FacetAllocator(B, U_MAX)


def _cost(u, e, w=1e3):
    return float(u.sum() + w * np.abs(e).sum())


@pytest.mark.parametrize("seed", range(5))
def test_feasible_demand_met_exactly_with_minimum_fuel(B, fa, seed):
    rng = np.random.default_rng(seed)
    for _ in range(20):
        d = np.concatenate([rng.normal(0.0, 30.0, 3), rng.normal(0.0, 150.0, 3)])
        u_ref, e_ref = linprog_alloc(B, d, U_MAX)
        if np.abs(e_ref).max() > 1e-6:
            continue  # not attainable: covered below
        u = fa.solve(d)
        assert np.abs(B @ u - d).max() < 1e-6  # demand met exactly
        assert u.min() >= 0.0 and u.max() <= U_MAX + 1e-9
        assert abs(u.sum() - u_ref.sum()) < 1e-6 * (1 + u_ref.sum())  # same optimum


def test_pure_torque_uses_couples(B, fa):
    d = np.array([0.0, 0.0, 0.0, 0.0, 300.0, 0.0])
    u = fa.solve(d)
    assert np.abs(B @ u - d).max() < 1e-9
    assert np.abs(B[:3] @ u).max() < 1e-9


def test_unattainable_demand_minimises_l1_error_within_bounds(B, fa):
    d = np.array([0.0, 0.0, 0.0, 5000.0, -4000.0, 3000.0])
    u1 = fa.solve(d)
    e1 = B @ u1 - d
    u2, e2 = linprog_alloc(B, d, U_MAX)
    assert u1.min() >= 0.0 and u1.max() <= U_MAX + 1e-9
    assert abs(_cost(u1, e1) - _cost(u2, e2)) < 1e-6 * _cost(u2, e2)


def test_zero_demand_zero_thrust(fa):
    u = fa.solve(np.zeros(6))
    assert np.abs(u).max() < 1e-12
