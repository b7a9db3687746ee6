"""Dispersion distributions: sampling of one parameter value from its YAML spec.

Purpose
    A dispersion spec is a mapping with ``dist`` and its figures; ``sample(spec, nominal,
    rng)`` returns the dispersed value with the shape of ``nominal`` (a number or a list
    of numbers: per-axis vectors draw every component independently).

Distributions (figures are scalars or per-axis lists; ``mean`` defaults to the nominal):
    normal        mean, std
    uniform       low, high (absolute), or half_width around the nominal
    truncnormal   mean, std and low/high (absolute) or sigma_limit (k: mean +- k std);
                  never returns a value outside the bounds
    attitude      sigma_deg (per axis), optional max_deg: the nominal value is a rotation
                  vector [deg] (e.g. modules.dke.params.dispersion.dattitude_B_deg); the
                  result is the rotation vector of q(nominal) (x) q(delta), delta a small
                  rotation drawn per body axis (N(0, sigma), rejected above max_deg)
    choice        values, optional p (probabilities): one of the values (any YAML value)
Options: ``relative: true`` makes std / half_width fractions of the nominal.

Deviations (``draw``): beside the value, what was sampled, as the campaign table holds it
(``dev:`` columns, atlas_sim.montecarlo.table): the value minus the nominal (same shape)
for normal, uniform and truncnormal; for attitude ``{"rotvec_deg": delta [deg] (3,), body
axes, "angle_deg": |delta| [deg]}``; for choice the chosen value.

Assumptions: quaternions scalar first, Hamilton product (atlas_core.frames).
"""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Mapping

import numpy as np

from atlas_core.config import ConfigError
from atlas_core.frames import qmul, quat_from_rotvec, rotvec_from_quat

DISTRIBUTIONS = {
    "normal": ({"std"}, {"mean", "relative"}),
    "uniform": (set(), {"low", "high", "half_width", "relative"}),
    "truncnormal": ({"std"}, {"mean", "low", "high", "sigma_limit", "relative"}),
    "attitude": ({"sigma_deg"}, {"max_deg"}),
    "choice": ({"values"}, {"p"}),
}


def check_spec(spec: Any, path: str) -> None:
    """Refuse a malformed spec with a ConfigError naming ``dispersions.<path>``."""
    where = f"dispersions.{path}"
    if not isinstance(spec, Mapping) or "dist" not in spec:
        raise ConfigError(f"{where}: expected a mapping with 'dist' (one of {', '.join(DISTRIBUTIONS)})")
    dist = spec["dist"]
    if dist not in DISTRIBUTIONS:
        raise ConfigError(f"{where}.dist: unknown distribution {dist!r} (known: {', '.join(DISTRIBUTIONS)})")
    required, optional = DISTRIBUTIONS[dist]
    for k in spec:
        if k != "dist" and k not in required | optional:
            raise ConfigError(f"{where}.{k}: unknown key for {dist} (known: {', '.join(sorted(required | optional))})")
    for k in required:
        if k not in spec:
            raise ConfigError(f"{where}.{k}: required for {dist}")
    if dist == "uniform" and not (("low" in spec and "high" in spec) or "half_width" in spec):
        raise ConfigError(f"{where}: uniform needs low and high, or half_width")
    if dist == "truncnormal" and not ("sigma_limit" in spec or "low" in spec or "high" in spec):
        raise ConfigError(f"{where}: truncnormal needs low/high or sigma_limit")
    if dist == "choice":
        vals = spec["values"]
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"{where}.values: expected a non-empty list")
        if "p" in spec:
            p = spec["p"]
            if not isinstance(p, list) or len(p) != len(vals) or abs(sum(p) - 1.0) > 1e-9 or min(p) < 0:
                raise ConfigError(f"{where}.p: expected {len(vals)} probabilities summing to 1")
    for k in ("std", "sigma_deg", "half_width"):
        if k in spec and np.any(np.asarray(spec[k], float) < 0):
            raise ConfigError(f"{where}.{k}: must be >= 0")


def _numeric(nominal: Any, path: str) -> np.ndarray:
    try:
        arr = np.asarray(nominal, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(
            f"dispersions.{path}: the nominal value {nominal!r} is not a number or a list of numbers"
        ) from None
    if arr.ndim > 1:
        raise ConfigError(f"dispersions.{path}: only numbers and flat per-axis lists can be dispersed")
    return arr


def _fig(spec: Mapping, key: str, shape: tuple, path: str, default=None) -> np.ndarray:
    v = spec.get(key, default)
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        return np.broadcast_to(arr, shape).astype(float)
    if arr.shape != shape:
        raise ConfigError(
            f"dispersions.{path}.{key}: {arr.size} values for a parameter of "
            f"{int(np.prod(shape)) if shape else 1} (give one per axis, or a single number)"
        )
    return arr


def _out(arr: np.ndarray, nominal: Any):
    return float(arr) if np.ndim(nominal) == 0 else [float(x) for x in arr]


def _with_dev(arr: np.ndarray, nom: np.ndarray, nominal: Any):
    """(value, value - nominal), both with the shape of ``nominal``."""
    value = _out(arr, nominal)
    return value, _out(np.asarray(value, float) - nom, nominal)


def sample(spec: Mapping, nominal: Any, rng: np.random.Generator, path: str = "<param>"):
    """One dispersed value of a parameter (``draw`` without the deviation)."""
    return draw(spec, nominal, rng, path)[0]


def draw(spec: Mapping, nominal: Any, rng: np.random.Generator, path: str = "<param>"):
    """One dispersed value of a parameter, and its deviation from the nominal.

    Parameters
    ----------
    spec : mapping
        The dispersion spec (see the module docstring); checked with ``check_spec``.
    nominal : float or list of float or any
        The parameter's value in the scenario (or its schema default); gives the shape.
    rng : numpy.random.Generator
        The run's stream for this parameter.
    path : str
        The parameter path, for error messages.

    Returns
    -------
    (value, deviation)
        value: float, list of float, or one of ``values`` (choice); deviation: see the
        module docstring (value - nominal; the attitude's small rotation; the choice).
    """
    check_spec(spec, path)
    dist = spec["dist"]
    if dist == "choice":
        vals = spec["values"]
        v = vals[int(rng.choice(len(vals), p=spec.get("p")))]
        return v, v
    nom = _numeric(nominal, path)
    shape = nom.shape
    if dist == "attitude":
        if shape != (3,):
            raise ConfigError(f"dispersions.{path}: attitude needs a 3-vector rotation parameter [deg]")
        sig = np.radians(_fig(spec, "sigma_deg", shape, path))
        cap = math.radians(float(spec["max_deg"])) if "max_deg" in spec else math.inf
        for _ in range(1000):
            delta = rng.standard_normal(3) * sig
            if np.linalg.norm(delta) <= cap:
                break
        else:
            raise ConfigError(f"dispersions.{path}.max_deg: too small for sigma_deg")
        q = qmul(quat_from_rotvec(np.radians(nom)), quat_from_rotvec(delta))
        return (
            [float(x) for x in np.degrees(rotvec_from_quat(q))],
            {
                "rotvec_deg": [float(x) for x in np.degrees(delta)],
                "angle_deg": float(np.degrees(np.linalg.norm(delta))),
            },
        )
    scale = np.abs(nom) if spec.get("relative") else np.ones(shape)
    mean = _fig(spec, "mean", shape, path, default=nom) if "mean" in spec else nom.astype(float)
    if dist == "normal":
        std = _fig(spec, "std", shape, path) * scale
        return _with_dev(mean + std * rng.standard_normal(shape), nom, nominal)
    if dist == "uniform":
        if "half_width" in spec:
            hw = _fig(spec, "half_width", shape, path) * scale
            lo, hi = mean - hw, mean + hw
        else:
            lo, hi = _fig(spec, "low", shape, path), _fig(spec, "high", shape, path)
        if np.any(hi < lo):
            raise ConfigError(f"dispersions.{path}: high < low")
        return _with_dev(lo + (hi - lo) * rng.random(shape), nom, nominal)
    # truncated normal, by inverse CDF between the bounds (exact, never outside)
    from scipy.special import ndtr, ndtri

    std = _fig(spec, "std", shape, path) * scale
    k = float(spec["sigma_limit"]) if "sigma_limit" in spec else math.inf
    lo = np.maximum(_fig(spec, "low", shape, path, -np.inf), mean - k * std)
    hi = np.minimum(_fig(spec, "high", shape, path, np.inf), mean + k * std)
    if np.any(hi < lo):
        raise ConfigError(f"dispersions.{path}: empty truncation interval")
    safe = np.where(std > 0, std, 1.0)
    a, b = ndtr((lo - mean) / safe), ndtr((hi - mean) / safe)
    u = a + (b - a) * rng.random(shape)
    x = np.where(std > 0, mean + safe * ndtri(np.clip(u, 1e-300, 1 - 1e-16)), np.clip(mean, lo, hi))
    return _with_dev(np.clip(x, lo, hi), nom, nominal)
