"""Warm-up hook of atlas_act (atlas_sim.warmup): the kernels the scenario runs do not reach.

A few cycles of the actuator model in PWM with and without sub-minimum carry and in PAM,
with engines commanded alike (the joint propagation) and an engine left out.
"""

from __future__ import annotations

import numpy as np


def run() -> None:
    """Step the model through ignition, throttling and RCS pulses in each modulation."""
    from atlas_act.main_engine import advance_group
    from atlas_act.testing import PERIOD_NS, make_model

    for over in (
        {},
        {"rcs": {"carry_subminimum": False}},
        {"rcs": {"modulation": "pam"}},
        {"main_engine": {"enabled": [True, False, True]}},
    ):
        m = make_model(over)
        on = np.zeros(m.n_rcs)
        on[[0, 5, 14]] = (0.01, 0.3 * PERIOD_NS / 1e9, 0.25)
        for k in range(12):
            m.command_me(k * PERIOD_NS, [True, True, True] if k < 10 else [False] * 3, [1.0 - 0.02 * k] * 3)
            m.command_rcs(on if k % 2 else np.zeros(m.n_rcs))
            m.update(k * PERIOD_NS)
        advance_group(m.engines, 12 * PERIOD_NS, 13 * PERIOD_NS)
