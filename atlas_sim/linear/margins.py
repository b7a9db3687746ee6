"""Stability margins of one SISO loop, with python-control.

Purpose
    From an open-loop transfer function L (continuous or discrete, the loop broken at the
    plant input, negative feedback), the classical margins a GNC engineer signs off:
    gain margin [dB], phase margin [deg], delay margin [s] and the crossover frequencies,
    plus pass/fail against requirements.
Assumptions
    Negative feedback around L. The delay margin is the extra pure delay that closes the
    phase margin at the gain crossover: PM [rad] / omega_c. An infinite gain margin (no
    phase crossover) is reported as ``None`` in JSON and passes any requirement.
References
    python-control ``stability_margins`` (the margins are its own result); Skogestad &
    Postlethwaite, Multivariable Feedback Control, 2nd ed., 2.4.3 (delay margin).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np


@dataclass(frozen=True)
class Requirements:
    """Margin requirements of a loop (scenario or campaign key ``margins:``)."""

    gain_margin_min_db: float = 6.0
    phase_margin_min_deg: float = 30.0
    delay_margin_min_s: float = 0.0


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float          # inf when the phase never crosses -180 deg
    phase_margin_deg: float        # inf when the gain never crosses 1
    delay_margin_s: float
    crossover_radps: float         # gain crossover (|L| = 1) [rad/s], nan if none
    phase_crossover_radps: float   # phase crossover (angle L = -180 deg) [rad/s], nan if none
    stable: bool                   # the closed loop 1 / (1 + L) is stable

    def passes(self, req: Requirements) -> dict[str, bool]:
        return {"gain_margin": self.stable and self.gain_margin_db >= req.gain_margin_min_db,
                "phase_margin": self.stable and self.phase_margin_deg >= req.phase_margin_min_deg,
                "delay_margin": self.stable and self.delay_margin_s >= req.delay_margin_min_s}

    def as_dict(self) -> dict:
        def f(v):
            return None if not math.isfinite(v) else round(float(v), 6)
        return {"gain_margin_db": f(self.gain_margin_db), "phase_margin_deg": f(self.phase_margin_deg),
                "delay_margin_s": f(self.delay_margin_s), "crossover_radps": f(self.crossover_radps),
                "phase_crossover_radps": f(self.phase_crossover_radps), "closed_loop_stable": self.stable}


def margins(L) -> Margins:
    """Margins of the open loop ``L`` (a python-control LTI system, SISO)."""
    gm, pm, _sm, w_pc, w_gc, _wms = ct.stability_margins(L)
    gm_db = 20.0 * math.log10(gm) if gm is not None and np.isfinite(gm) and gm > 0 else math.inf
    pm = float(pm) if pm is not None and np.isfinite(pm) else math.inf
    w_gc = float(w_gc) if w_gc is not None and np.isfinite(w_gc) and w_gc > 0 else math.nan
    w_pc = float(w_pc) if w_pc is not None and np.isfinite(w_pc) and w_pc > 0 else math.nan
    dm = math.radians(pm) / w_gc if math.isfinite(pm) and math.isfinite(w_gc) and pm > 0 else (
        math.inf if not math.isfinite(pm) else 0.0)
    cl = ct.feedback(L, 1)
    poles = cl.poles()
    stable = bool(np.all(np.abs(poles) < 1.0 - 1e-12)) if L.isdtime(strict=True) else bool(np.all(poles.real < 0.0))
    return Margins(gm_db, pm, dm, w_gc, w_pc, stable)
