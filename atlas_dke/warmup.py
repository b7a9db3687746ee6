"""Warm-up hook of atlas_dke (atlas_sim.warmup): the kernels the scenario runs do not reach.

The Python entries ``DkeModel.rhs`` / ``step``, the spherical-harmonic and J2 entries, a terrain height map
and the DP5 integrator.
"""

from __future__ import annotations

import numpy as np


def run() -> None:
    """Fly a few DKE steps in each configuration the scenarios do not use."""
    from atlas_core.config import build
    from atlas_dke import gravity
    from atlas_dke.bench import representative_profile
    from atlas_dke.model import DkeModel
    from atlas_dke.params import Params

    rng = np.random.default_rng(0)
    for over in (
        {"integrator": {"method": "dp5"}},
        {"gravity": {"model": "j2", "sh_update_s": 0.0}},
        {"gravity": {"model": "sh", "sh_update_s": 0.0}},
        {"gravity": {"model": "point_mass"}, "slosh": {"enabled": False}},
    ):
        m = DkeModel(build(Params, over, "warmup"))
        m.truth()
        for i in range(1, 5):
            if i % 2 == 1:
                m.add_profile(*representative_profile(i // 2, rng))
            m.propagate(i * 125_000_000)
        m.truth()
        m.take_imu()
        m.com_state()
        m.step(0.5, m.x, 0.01)
        m.rhs(0.5, m.x)
    f = gravity.SphericalHarmonicField(gravity.load_table(degree=4))
    f.perturbation_M(1.8e6, 0.0, 1e4)
    f.perturbation_I(1.0, 1.8e6, 0.0, 1e4)
    gravity.j2_perturbation(1.8e6, 0.0, 1e4)
    m.terrain.height_at_en(0.0, 0.0)
