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
    crossovers; the upward gain margin is 1/|L| at the phase crossover with |L| < 1 closest
    to 1 (the gain increase that destabilises), the downward one the same for |L| > 1 (a
    conditionally stable loop, e.g. an inner loop under a closed outer loop). The delay
    margin is PM [rad] / omega_c at the worst crossover.
Assumptions
    Negative feedback around L. No phase crossover: infinite gain margin (``None`` in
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


def frequency_grid(L) -> np.ndarray:
    """Log-spaced frequencies [rad/s]: up to just below Nyquist for a sampled loop."""
    hi = math.pi / L.dt * (1 - 1e-6) if L.isdtime(strict=True) else 1e4
    return np.logspace(-4, math.log10(hi), GRID_POINTS)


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


def margins(L) -> Margins:
    """Margins of the open loop ``L`` (a python-control LTI system, SISO)."""
    w = frequency_grid(L)
    H = np.asarray(ct.frequency_response(L, w).complex).ravel()
    mag = np.abs(H)
    # gain crossovers
    pm, w_gc = math.inf, math.nan
    for i in np.flatnonzero(np.diff(np.sign(mag - 1.0)) != 0):
        wc = _bisect(L, lambda h: abs(h) - 1.0, w[i], w[i + 1])
        ph = math.degrees(math.atan2(_L(L, wc).imag, _L(L, wc).real))  # (-180, 180]
        p = 180.0 + ph if ph <= 0 else ph - 180.0
        if p < pm:
            pm, w_gc = p, wc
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
    dm = (
        math.radians(pm) / w_gc
        if math.isfinite(pm) and math.isfinite(w_gc) and pm > 0
        else (math.inf if not math.isfinite(pm) else 0.0)
    )
    return Margins(up, pm, dm, w_gc, w_pc, closed_loop_stable(L), down)


def closed_loop_stable(L) -> bool:
    """1 / (1 + L) stable; modes on the stability boundary within 1e-6 (uncontrolled
    integrators of the plant, e.g. the position in a rate loop) count as stable."""
    poles = ct.feedback(L, 1).poles()
    if L.isdtime(strict=True):
        return bool(np.all(np.abs(poles) < 1.0 + 1e-6))
    return bool(np.all(poles.real < 1e-6))
