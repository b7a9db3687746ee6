"""Small-vector helpers for the 8 Hz loop: 3-vector cross products and norms on floats.

Purpose: numpy's general ``cross``/``norm`` cost ~10x more than the arithmetic on three
floats; these give the same results for shape (3,) (and (n, 3) for ``cross_rows``).
"""
from __future__ import annotations

import math

import numpy as np


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors."""
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    b0, b1, b2 = b.tolist() if isinstance(b, np.ndarray) else b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b for (n, 3) arrays (either may be (3,), broadcast)."""
    a = np.atleast_2d(a)
    b = np.atleast_2d(b)
    out = np.empty((max(a.shape[0], b.shape[0]), 3))
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def norm3(a) -> float:
    a0, a1, a2 = a.tolist() if isinstance(a, np.ndarray) else a
    return math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)


def skew3(v) -> np.ndarray:
    x, y, z = v.tolist() if isinstance(v, np.ndarray) else v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
