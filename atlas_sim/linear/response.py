"""Step-response figures: overshoot and settling time, the same way for linear and nonlinear runs."""

from __future__ import annotations

import numpy as np


def step_metrics(t_s: np.ndarray, y: np.ndarray, final: float, band: float = 0.05) -> dict:
    """Overshoot [fraction of the final value] and settling time [s] (last exit from
    the +-band x final band) of a step response y(t) that starts at t_s[0]."""
    t_s, y = np.asarray(t_s, dtype=float), np.asarray(y, dtype=float)
    over = float(max(0.0, (np.max(y) - final) / final)) if final > 0 else float(max(0.0, (final - np.min(y)) / -final))
    outside = np.flatnonzero(np.abs(y - final) > band * abs(final))
    settle = (
        float(t_s[outside[-1] + 1] - t_s[0])
        if outside.size and outside[-1] + 1 < len(t_s)
        else (float("inf") if outside.size else 0.0)
    )
    return {"overshoot": over, "settling_time_s": settle, "peak_time_s": float(t_s[np.argmax(y)] - t_s[0])}
