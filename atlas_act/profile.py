"""Piecewise-linear profiles over one actuator cycle: merge, resample, cut, integrate.

Purpose
    The algebra of the actuator output. A profile is ``(b, S, E)``: integer-ns segment
    boundaries ``b`` (shape (n+1,), strictly increasing), and per segment the channel
    values at its start ``S`` and end ``E`` (shape (n, m)); each channel varies linearly
    across a segment, and may jump at a boundary. DKE integrates exactly this, so the
    impulse and mass of a segment are ``(S + E) / 2 * h``.

Assumptions
    All profiles of one cycle share the first and last boundary. Channel layout is the
    caller's (ACT uses force(3), torque(3), mass flow(...)).

Pure numpy; no ROS import.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel

NS = 1_000_000_000


def resample(b: np.ndarray, S: np.ndarray, E: np.ndarray, grid: np.ndarray):
    """Values of profile (b, S, E) on the segments of a finer ``grid``.

    ``grid`` must contain every boundary of ``b`` (it refines it). Returns (S', E') of
    shape (len(grid) - 1, m).
    """
    if len(b) == len(grid):  # same grid (grid refines b, so equal lengths mean equal)
        return S, E
    left = grid[:-1]
    right = grid[1:]
    k = np.searchsorted(b, left, side="right") - 1
    b0 = b[k]
    h = (b[k + 1] - b0).astype(float)
    fl = ((left - b0) / h)[:, None]
    fr = ((right - b0) / h)[:, None]
    Sk = S[k]
    dk = E[k] - Sk
    return Sk + dk * fl, Sk + dk * fr


def merge(profiles):
    """Sum of profiles on the union of their boundaries (equal edges merged)."""
    if len(profiles) == 1:
        return profiles[0]
    grid = np.unique(np.concatenate([p[0] for p in profiles]))
    S_tot = None
    E_tot = None
    for b, S, E in profiles:
        s, e = resample(b, S, E, grid)
        if S_tot is None:
            S_tot, E_tot = s.copy(), e.copy()
        else:
            S_tot += s
            E_tot += e
    return grid, S_tot, E_tot


@kernel
def merge_linear_constant_into(mb, mS, mE, rb, rS, grid, S, E):
    """Sum of the profile (mb, mS, mE) and the piecewise-constant (rb, rS) on the union of
    their boundaries, written to grid, S, E (preallocated, len(mb) + len(rb) - 1 rows at
    least); returns the number of segments."""
    m = mS.shape[1]
    t_end = mb[mb.shape[0] - 1]
    i = 0
    j = 0
    n = 0
    t = mb[0]
    grid[0] = t
    while t < t_end:
        nxt = min(mb[i + 1], rb[j + 1])
        inv_h = 1.0 / (mb[i + 1] - mb[i])
        fl = (t - mb[i]) * inv_h
        fr = (nxt - mb[i]) * inv_h
        for c in range(m):
            s0 = mS[i, c] + rS[j, c]
            d = mE[i, c] - mS[i, c]
            S[n, c] = s0 + d * fl
            E[n, c] = s0 + d * fr
        n += 1
        grid[n] = nxt
        t = nxt
        if mb[i + 1] == nxt:
            i += 1
        if rb[j + 1] == nxt:
            j += 1
    return n


def integral(b: np.ndarray, S: np.ndarray, E: np.ndarray) -> np.ndarray:
    """Integral over the whole profile of each channel, shape (m,) [channel unit * s]."""
    h = (b[1:] - b[:-1]) * (0.5 / NS)
    return h @ (S + E)


def cut_at_mass(b: np.ndarray, S: np.ndarray, E: np.ndarray, col: int, mass_kg: float):
    """Stop the whole profile when the mass flow in channel ``col`` has used ``mass_kg``.

    The segment in which the integral of ``S[:, col] .. E[:, col]`` reaches ``mass_kg``
    is split at that instant (rounded to the ns); every channel is zero after it, and
    the end values of the split piece are scaled so that its mass is exactly what was
    left. Returns (b, S, E, depleted).
    """
    h = np.diff(b).astype(float) / NS
    m_seg = 0.5 * h * (S[:, col] + E[:, col])
    total = float(m_seg.sum())
    if total <= mass_kg:
        return b, S, E, False
    cum = np.cumsum(m_seg)
    j = int(np.searchsorted(cum, mass_kg, side="left"))  # segment where it runs out
    left_kg = mass_kg - (float(cum[j - 1]) if j > 0 else 0.0)
    left_kg = max(left_kg, 0.0)
    a = float(S[j, col])
    c = float(E[j, col])
    hj = h[j]
    # a s + (c - a) s^2 / (2 h) = left_kg, smallest root in [0, h]
    k2 = (c - a) / (2.0 * hj)
    if abs(k2) < 1e-300:
        s = left_kg / a if a > 0.0 else hj
    else:
        disc = max(a * a + 4.0 * k2 * left_kg, 0.0)
        s = 2.0 * left_kg / (a + math.sqrt(disc)) if (a + math.sqrt(disc)) > 0.0 else hj
    s_ns = int(round(s * NS))
    s_ns = min(max(s_ns, 0), int(b[j + 1] - b[j]))
    t_cut = int(b[j]) + s_ns
    frac = s_ns / float(b[j + 1] - b[j])
    end_j = S[j] + (E[j] - S[j]) * frac
    if s_ns > 0:
        # scale the end so that the piece uses exactly left_kg
        want = 2.0 * left_kg / (s_ns / NS) - a
        have = float(end_j[col])
        if have > 0.0:
            end_j = end_j * (max(want, 0.0) / have)
    m = S.shape[1]
    zero = np.zeros((1, m))
    if s_ns > 0:
        nb = np.concatenate([b[: j + 1], [t_cut], b[-1:]]) if t_cut < b[-1] else np.concatenate([b[: j + 1], b[-1:]])
        nS = np.vstack([S[:j], S[j : j + 1]] + ([zero] if t_cut < b[-1] else []))
        nE = np.vstack([E[:j], end_j[None, :]] + ([zero] if t_cut < b[-1] else []))
    else:
        nb = np.concatenate([b[: j + 1], b[-1:]])
        nS = np.vstack([S[:j], zero]) if j > 0 else zero
        nE = np.vstack([E[:j], zero]) if j > 0 else zero.copy()
    return nb.astype(np.int64), nS, nE, True
