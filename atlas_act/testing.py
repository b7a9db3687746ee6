"""Builders for tests and benchmarks of atlas_act (pure; no ROS import).

``ideal_params(...)``: Params with every per-run error set to zero (so the analytic
truth is the nominal one), with nested overrides; ``make_model(...)``: an
ActuatorModel on the default vehicle; ``evaluate(b, S, E, t)``: the value of a
piecewise-linear profile at given times (right-continuous), for comparisons.
"""

from __future__ import annotations

from typing import Any
from collections.abc import Mapping

import numpy as np

from atlas_act.model import ActuatorModel
from atlas_act.params import Params
from atlas_core.config import build
from atlas_core.seeding import stream
from atlas_core.vehicle import Vehicle

PERIOD_NS = 250_000_000

_ZERO_ERRORS = {
    "main_engine": {
        "thrust_bias_sigma_N": 0.0,
        "thrust_scale_sigma": 0.0,
        "misalignment_sigma_deg": 0.0,
        "isp_sigma_frac": 0.0,
    },
    "rcs": {"thrust_scale_sigma": 0.0, "misalignment_sigma_deg": 0.0},
    "gauging": {
        "main_noise_sigma_kg": 0.0,
        "main_bias_sigma_kg": 0.0,
        "rcs_noise_sigma_kg": 0.0,
        "rcs_bias_sigma_kg": 0.0,
    },
}


def _deep_merge(a: Mapping[str, Any], b: Mapping[str, Any]) -> dict:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in a.items()}
    for k, v in (b or {}).items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def ideal_mapping(overrides: Mapping[str, Any] | None = None) -> dict:
    """The params mapping with zero per-run errors, plus ``overrides`` (nested)."""
    return _deep_merge(_ZERO_ERRORS, overrides or {})


def ideal_params(overrides: Mapping[str, Any] | None = None) -> Params:
    return build(Params, ideal_mapping(overrides), "modules.act.params")


def make_model(
    params: Params | Mapping[str, Any] | None = None,
    vehicle: Vehicle | None = None,
    seed: int = 1,
    period_ns: int = PERIOD_NS,
) -> ActuatorModel:
    """An ActuatorModel (Params or mapping; None: defaults with real error draws)."""
    if not isinstance(params, Params):
        params = build(Params, params or {}, "modules.act.params")
    return ActuatorModel(params, vehicle or Vehicle(), period_ns, lambda s: stream(seed, "act", s))


def evaluate(b: np.ndarray, S: np.ndarray, E: np.ndarray, t_ns: np.ndarray) -> np.ndarray:
    """Values (len(t), m) of the profile at times t (segment containing t: b[k] <= t < b[k+1])."""
    t = np.asarray(t_ns, dtype=np.int64)
    k = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(b) - 2)
    f = ((t - b[k]) / (b[k + 1] - b[k]).astype(float))[:, None]
    return S[k] + (E[k] - S[k]) * f
