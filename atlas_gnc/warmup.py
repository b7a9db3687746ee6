"""Warm-up hook of atlas_gnc (atlas_sim.warmup): the kernels the scenario runs do not reach.

LCNS (its link is disabled in the standard scenarios), the facet and HiGHS allocators,
the start in a later phase, the braking re-plan after an engine out, and the Python entries the tests call (the Apollo law, the
gravity entry, and the inline kernels ``inject`` and ``pid_update`` called alone).
"""

from __future__ import annotations

import numpy as np


def run() -> None:
    """A few flight-software steps in each configuration the scenarios do not use."""
    from atlas_core.gravity import low_degree_I
    from atlas_core.interfaces import T_ME, T_RCS, T_TEL
    from atlas_core.module import RunContext
    from atlas_gnc import guidance as gd
    from atlas_gnc.module import GncModule
    from atlas_gnc.modes import PITCHUP
    from atlas_gnc.samples import LcnsSample, SensorFrame

    ctx = RunContext(
        name="gnc",
        seed=1,
        period_ns=125_000_000,
        offset_ns=0,
        output_period_ns={T_ME: 250_000_000, T_RCS: 250_000_000, T_TEL: 125_000_000},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
        mission={"site_downrange_deg": 22.0},
    )
    start_l = {"start_r_L_m": [-300.0, 0.0, 400.0], "start_v_L_mps": [10.0, 0.0, -8.0]}
    for params in (
        {"command": {"allocator": "facet"}},
        {"command": {"allocator": "linprog"}},
        {"start_mode": "approach", "init": start_l},
        {"start_mode": "terminal", "init": start_l},
    ):
        m = GncModule(params, ctx)
        f = m.fsw
        for k in range(4):
            t_ns = k * 125_000_000
            fr = SensorFrame()
            r = f.nav.r
            sats = np.array([r[0] + 5e6, r[1], r[2] + 3e6, r[0], r[1] + 6e6, r[2]])
            d = np.linalg.norm(sats.reshape(2, 3) - r, axis=1)
            fr.lcns.append(LcnsSample(t_ns, d, np.zeros(2), sats, np.zeros(6), 5.0, 0.01))
            f.step(t_ns, fr, k % 2 == 0)
        if f.g.plan is not None:  # the pitch-up check of the plan (nominal runs reach it after ~4 s)
            f.phases[PITCHUP].pitch_error(f.g, 0.5)
    from atlas_core.frames import MU_MOON_M3PS2
    from atlas_gnc.retarget import BrakingReplan

    R = 1737.4e3
    BrakingReplan(f.cfg, MU_MOON_M3PS2, 320.0).predict(
        [R + 20e3, 0.0, 0.0], [0.0, 800.0, 0.0], [0.0, R, 0.0], R, 6000.0, 6000.0, 12000.0
    )
    out = np.zeros(3)
    gd.polynomial_accel(np.zeros(3), np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 10.0, 12.0, out)
    low_degree_I(np.array([1.8e6, 0.0, 0.0]), 0.0)
    from atlas_gnc.control import channel_gains, pid_update
    from atlas_gnc.navigation import N, inject

    nav = f.nav
    inject(nav.x, nav.corr, np.zeros(N), np.zeros(8))
    pid_update(channel_gains(f.cfg.control.approach), np.zeros(3), 0, 1.0, 0.0, 0.1, False)
