"""Stability margins of one SISO loop, from python-control frequency responses.

Purpose
    From an open-loop transfer function L (continuous or discrete, the loop broken at one
    signal, negative feedback), the classical margins a GNC engineer signs off: the gain
    margins upward and downward [dB], the phase margin [deg], the delay margin [s] and the
    crossover frequencies, plus pass/fail against requirements.
Method
    L(j w) (python-control ``frequency_response``) on a dense log grid, up to just below
    Nyquist for a sampled loop; every crossing of |L| = 1 and of the negative real axis is
    refined by bisection on L itself. The phase margin is the smallest over the gain
    crossovers of the distance to the nearest critical point (-180 deg + k 360 deg) on the
    Nichols chart, 180 deg - |phase| with the phase in (-180, 180]: a lightly damped slosh
    resonance that lifts |L| above 1 with its phase far from -180 deg (phase-stabilised) has
    a large margin there, whether its phase reads +24 deg or -336 deg; whether the loop is
    stable at all is the closed loop's poles (``closed_loop_stable``), not the margin's
    sign. The upward gain margin is 1/|L| at the phase crossover with |L| < 1 closest to 1 (the gain increase that destabilises), the downward one the same for |L| > 1 (a
    conditionally stable loop, e.g. an inner loop under a closed outer loop). The delay
    margin is the smallest delay that brings one crossover's phase down onto a critical
    point: min over the crossovers of ((phase + 180 deg) mod 360 deg) / omega_c.
Assumptions
    Negative feedback around L. A frozen-time loop is read only at the frequencies where it
    holds, from one period per flight up (``frozen_time_min_radps``). No phase crossover: infinite gain margin (``None`` in
    JSON), which passes any requirement.
References
    python-control ``stability_margins`` (the tests compare with it); Skogestad &
    Postlethwaite, Multivariable Feedback Control, 2nd ed., 2.4.3 (delay margin).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from atlas_sim.linear.requirements import Requirements

GRID_POINTS = 4000


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float  # upward; inf when no phase crossover has |L| < 1
    phase_margin_deg: float  # inf when the gain never crosses 1
    delay_margin_s: float
    crossover_radps: float  # gain crossover (|L| = 1) [rad/s], nan if none
    phase_crossover_radps: float  # phase crossover of the upward margin [rad/s], nan if none
    stable: bool  # the closed loop 1 / (1 + L) is stable
    gain_margin_down_db: float = -math.inf  # downward (negative dB); -inf when there is none

    def passes(self, req: Requirements) -> dict[str, bool]:
        return {
            "gain_margin": self.stable
            and self.gain_margin_db >= req.gain_margin_min_db
            and self.gain_margin_down_db <= -req.gain_margin_min_db,
            "phase_margin": self.stable and self.phase_margin_deg >= req.phase_margin_min_deg,
            "delay_margin": self.stable and self.delay_margin_s >= req.delay_margin_min_s,
        }

    def as_dict(self) -> dict:
        def f(v):
            return None if not math.isfinite(v) else round(float(v), 6)

        return {
            "gain_margin_db": f(self.gain_margin_db),
            "gain_margin_down_db": f(self.gain_margin_down_db),
            "phase_margin_deg": f(self.phase_margin_deg),
            "delay_margin_s": f(self.delay_margin_s),
            "crossover_radps": f(self.crossover_radps),
            "phase_crossover_radps": f(self.phase_crossover_radps),
            "closed_loop_stable": self.stable,
        }


def json_safe(obj):
    """``obj`` with every infinite or NaN float replaced by None (JSON has no infinity)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def frequency_grid(L, w_min: float = 1e-4) -> np.ndarray:
    """Log-spaced frequencies [rad/s] from ``w_min``, up to just below Nyquist for a sampled loop."""
    hi = math.pi / L.dt * (1 - 1e-6) if L.isdtime(strict=True) else 1e4
    return np.logspace(math.log10(w_min), math.log10(hi), GRID_POINTS)


def _L(L, w: float) -> complex:
    return complex(np.asarray(ct.frequency_response(L, [w]).complex).ravel()[0])


def _bisect(L, fn, a: float, b: float) -> float:
    fa = fn(_L(L, a))
    for _ in range(60):
        m = math.sqrt(a * b)
        fm = fn(_L(L, m))
        if (fm > 0) == (fa > 0):
            a, fa = m, fm
        else:
            b = m
        if b / a - 1.0 < 1e-13:
            break
    return math.sqrt(a * b)


def margins(L, w_min: float = 1e-4) -> Margins:
    """Margins of the open loop ``L`` (a python-control LTI system, SISO), read at the
    frequencies from ``w_min`` [rad/s] up (``frozen_time_min_radps`` for a frozen-time model)."""
    w = frequency_grid(L, w_min)
    H = np.asarray(ct.frequency_response(L, w).complex).ravel()
    mag = np.abs(H)
    # gain crossovers: the phase margin is the distance to the nearest critical point, the
    # delay margin the smallest lag that brings a crossover down onto one
    pm, w_gc, dm = math.inf, math.nan, math.inf
    for i in np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0):
        wc = _bisect(L, lambda h: abs(h) - 1.0, w[i], w[i + 1])
        h = _L(L, wc)
        ph = math.degrees(math.atan2(h.imag, h.real))  # (-180, 180]
        p = 180.0 - abs(ph)
        if p < pm:
            pm, w_gc = p, wc
        dm = min(dm, math.radians((ph + 180.0) % 360.0) / wc)
    # phase crossovers: the Nyquist curve crossing the negative real axis
    up, down, w_pc = math.inf, -math.inf, math.nan
    im = H.imag
    for i in np.flatnonzero((np.diff(np.sign(im)) != 0) & ((H.real[:-1] < 0) | (H.real[1:] < 0))):
        wp = _bisect(L, lambda h: h.imag, w[i], w[i + 1])
        h = _L(L, wp)
        if h.real >= 0:
            continue
        g = 20.0 * math.log10(1.0 / abs(h.real))
        if g > 0 and g < up:
            up, w_pc = g, wp
        elif g < 0 and g > down:
            down = g
    return Margins(up, pm, dm, w_gc, w_pc, closed_loop_stable(L), down)


def frozen_time_min_radps(duration_s: float) -> float:
    """The lowest frequency [rad/s] at which a frozen-time model of a flight that lasts
    ``duration_s`` is read: one period in the flight, 2 pi / duration. A slower perturbation
    never completes a cycle, and the trajectory (mass, thrust, attitude, the phase's gains)
    changes under it: the LTI model says nothing there. The nominal's braking inner loop
    would otherwise show a 4.3 dB gain margin at 0.00095 rad/s, a period of 1.8 h in a
    descent of 16 min; every loop crossover of the descent is above 0.1 rad/s."""
    return 2.0 * math.pi / max(duration_s, 1e-3)


def closed_loop_stable(L) -> bool:
    """1 / (1 + L) stable, judged on the modes of the loop: a closed-loop mode that the break's
    input does not excite or its output does not see (PBH test, ``_in_loop``) is not this
    loop's, whatever its growth. The translation of a phase without position feedback is
    such a mode: it drifts with the Moon's gravity gradient (|z| = 1.0003 per 0.25 s in the
    nominal's braking, a time constant of about 750 s) and no loop can change that. Modes on
    the stability boundary within 1e-6 (uncontrolled integrators) count as stable."""
    cl = ct.ss(ct.feedback(L, 1))  # a transfer function gets its state-space realisation
    A, B, C = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (cl.A, cl.B, cl.C))
    if A.size == 0:
        return True
    poles = np.linalg.eigvals(A)
    out = np.abs(poles) >= 1.0 + 1e-6 if L.isdtime(strict=True) else poles.real >= 1e-6
    return not any(_in_loop(A, B, C, lam) for lam in poles[out])


HIDDEN_TOL = 1e-9  # PBH rank test: smallest singular value relative to the largest


def _in_loop(A, B, C, lam) -> bool:
    """Mode ``lam`` of (A, B, C) is both controllable and observable (Popov-Belevitch-Hautus):
    [lam I - A, B] and [lam I - A; C] keep full rank. The drift modes of the descent's loops
    measure 1e-14 to 1e-21 on this test, the loop's own modes above 1e-4."""
    M = lam * np.eye(A.shape[0]) - A
    for X in (np.hstack([M, B]), np.vstack([M, C])):
        s = np.linalg.svd(X, compute_uv=False)
        if s[-1] <= HIDDEN_TOL * s[0]:
            return False
    return True
