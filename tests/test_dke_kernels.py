"""DKE kernels: what production runs is compiled once, by the warm-up, and behaves as interpreted.

Independent truths: the count of numba compilations in this process (zero after the warm-up
of ``./atlas``), and the interpreted Python of the same kernel source (``py_func``).
"""

import os

import numpy as np
import pytest

from atlas_core.config import build
from atlas_core.jit import count_compilations
from atlas_dke.bench import representative_profile
from atlas_dke.dynamics import N_STATE, rhs_to
from atlas_dke.model import DkeModel
from atlas_dke.params import Params

JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") == "0"


def _fly(m, n_steps, rng):
    for i in range(1, n_steps + 1):
        if i % 2 == 1:
            m.add_profile(*representative_profile(i // 2, rng))
        m.propagate(i * 125_000_000)
        m.truth()
        m.take_imu()


@pytest.mark.skipif(not JIT, reason="kernels run interpreted")
@pytest.mark.parametrize("over", [{}, {"integrator": {"method": "dp5"}}, {"gravity": {"model": "j2"}}])
def test_dke_steps_compile_nothing_after_the_warm_up(over):
    # GIVEN the kernel cache that ./atlas warmed
    counter = count_compilations()
    # WHEN a model is built and flown through profiles in the configurations the scenarios use
    _fly(DkeModel(build(Params, over, "p")), 8, np.random.default_rng(1))
    # THEN no kernel was compiled in this process
    assert counter.names == []


@pytest.mark.skipif(not JIT, reason="kernels run interpreted")
def test_compiled_rhs_matches_its_interpreted_source():
    # GIVEN a model in flight (thrust, slosh, spherical harmonics, gravity gradient)
    m = DkeModel(build(Params, {"slosh": {"initial_displacement_m": [0.02, -0.01]}}, "p"))
    _fly(m, 6, np.random.default_rng(2))
    a = m.ar
    x = a.x.copy()
    # WHEN the right-hand side is evaluated compiled and interpreted from the same source
    d_jit = rhs_to(0.7, x, a.F, a.M, a.P, m.G, a.D, np.zeros(N_STATE))
    d_py = rhs_to.py_func(0.7, x, a.F, a.M, a.P, m.G, a.D, np.zeros(N_STATE))
    # THEN they agree to rounding (no fastmath: the same IEEE operations)
    assert np.allclose(d_jit, d_py, rtol=1e-13, atol=1e-15)
