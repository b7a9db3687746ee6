"""Propellant bookkeeping of the four main tanks and the RCS tank, and its gauging.

Purpose
    ACT knows the mass flow it commands; it keeps its own account of each tank (DKE
    integrates the same mass flow from the actuator profile for the truth), stops the
    flow from an empty tank, and gives the GNC a measured remaining propellant.

Feed logic
    The main engines draw from the four main tanks in proportion to what each holds
    at the start of the cycle (w_i = m_i / sum m). With equal loads (the default) this is
    the equal draw of a balanced feed; with unequal loads it keeps the tanks' ratio, so
    all four run dry together and the lateral CoM does not drift. The RCS draws from the
    RCS tank only.

Gauging
    measured_i = max(0, m_i + b_i + n_i): per-run bias b_i ~ N(0, sigma_b) and per-sample
    noise n_i ~ N(0, sigma_n), per tank (drawn in blocks of samples, the numbers of one
    draw per sample). The stated 1-sigma of the total is
    sqrt(sum_i (sigma_b_i^2 + sigma_n_i^2)).

Pure numpy; no ROS import.
"""

from __future__ import annotations

import numpy as np


# tank state layout: the main tanks [kg], then the RCS tank [kg], then the main total [kg]
class Tanks:
    """Propellant per tank: ``main_kg`` (n,), ``rcs_kg``, ``main_total_kg``, all held in one
    array ``x`` (n + 2,) = [main tanks, RCS tank, main total] updated in place (the cycle
    kernel of atlas_act.cycle shares it)."""

    def __init__(self, main_kg, rcs_kg: float):
        self.main0 = np.asarray(main_kg, dtype=float).copy()
        self.rcs0 = float(rcs_kg)
        self.n_main = len(self.main0)
        self.x = np.zeros(self.n_main + 2)
        self.main_kg = self.x[: self.n_main]  # a view
        self.reset()

    rcs_kg = property(lambda s: float(s.x[s.n_main]), lambda s, v: s.x.__setitem__(s.n_main, v))
    main_total_kg = property(lambda s: float(s.x[s.n_main + 1]), lambda s, v: s.x.__setitem__(s.n_main + 1, v))

    def reset(self) -> None:
        self.main_kg[:] = self.main0
        self.main_total_kg = float(self.main_kg.sum())
        self.rcs_kg = self.rcs0

    def feed_weights(self) -> np.ndarray:
        """Share of the main-engine flow drawn from each main tank (sums to 1, or all 0)."""
        if self.main_total_kg <= 0.0:
            return np.zeros_like(self.main_kg)
        return self.main_kg * (1.0 / self.main_total_kg)

    def draw_fed(self, main_kg: float, rcs_kg: float) -> None:
        """Remove one cycle's propellant: ``main_kg`` through the feed logic (each tank
        gives its share w_i main_kg, i.e. all scale by 1 - main_kg / total), ``rcs_kg``
        from the RCS tank [kg]."""
        if main_kg > 0.0 and self.main_total_kg > 0.0:
            f = max(1.0 - main_kg / self.main_total_kg, 0.0)
            self.main_kg[:] = self.main_kg * f
            self.main_total_kg = float(self.main_kg.sum()) if f > 0.0 else 0.0
        self.rcs_kg = max(self.rcs_kg - float(rcs_kg), 0.0)

    def empty_main(self) -> None:
        self.main_kg[:] = 0.0
        self.main_total_kg = 0.0

    def all_kg(self) -> np.ndarray:
        """(5,): the four main tanks, then the RCS tank [kg]."""
        return self.x[: self.n_main + 1].copy()


class Gauge:
    """Measured propellant per tank: true + per-run bias + per-sample noise.

    Parameters
    ----------
    p : atlas_act.params.GaugingParams
    n_main : int
    rng_bias, rng_noise : numpy Generators (separate streams)
    """

    BLOCK = 256  # samples drawn at once: the same numbers as one draw per sample, in order

    def __init__(self, p, n_main: int, rng_bias: np.random.Generator, rng_noise: np.random.Generator):
        self.sig_n = np.append(np.full(n_main, p.main_noise_sigma_kg), p.rcs_noise_sigma_kg)
        sig_b = np.append(np.full(n_main, p.main_bias_sigma_kg), p.rcs_bias_sigma_kg)
        self.bias_kg = rng_bias.normal(0.0, 1.0, n_main + 1) * sig_b
        self.rng = rng_noise
        self.sigma_total_kg = float(np.sqrt(np.sum(sig_b**2 + self.sig_n**2)))
        self.draws = np.zeros((self.BLOCK, n_main + 1))  # standard normal draws, refilled in place
        self._next = self.BLOCK
        self.par = np.concatenate([self.bias_kg, self.sig_n])  # [bias (5), noise sigma (5)] for kernels

    def next_row(self) -> int:
        """The row of ``draws`` of the next sample (a new block drawn when one is used up)."""
        if self._next == self.BLOCK:
            self.draws[:] = self.rng.normal(0.0, 1.0, self.draws.shape)
            self._next = 0
        self._next += 1
        return self._next - 1

    def measure(self, true_kg: np.ndarray, row: int | None = None):
        """(measured per tank (5,), measured total, 1-sigma of the total) [kg], with the draws
        of ``row`` (default: the next)."""
        noise = self.draws[self.next_row() if row is None else row] * self.sig_n
        m = np.maximum(true_kg + self.bias_kg + noise, 0.0)
        return m, float(m.sum()), self.sigma_total_kg
