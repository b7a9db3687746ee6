"""Typed parameters of the actuator module (scenario key ``modules.<name>.params``).

Built with ``atlas_core.config.build(Params, mapping, f"modules.{ctx.name}.params")``;
an empty mapping gives the defaults. Units are in the key names and the values are
used as given (seconds, newtons, kilograms, degrees converted once in the models).

Defaults come from ../../shared/REFERENCE.md ("Vehicle"); figures marked [est.] there
are engineering estimates and are parameters for that reason. The engine and RCS
thrust levels and specific impulses are shared vehicle figures (``vehicle:`` key,
atlas_sim/vehicle.py), not ACT parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

MODULATIONS = ("pwm", "pam")
POLICIES = ("hold", "shutoff")


def _require(cond: bool, key: str, what: str) -> None:
    if not cond:
        raise ValueError(f"{key}: {what}")


def _finite(*pairs) -> None:
    for key, value in pairs:
        _require(math.isfinite(value), key, f"must be finite, got {value!r}")


@dataclass(frozen=True)
class MainEngineParams:
    """Main engines (3 x 6 kN class, on/off plus throttle 50-100 %)."""

    enabled: tuple[bool, ...] = (True, True, True)  # an off-line engine refuses on-commands
    on_delay_s: float = 0.10  # on-command -> start of thrust build-up [est.]
    off_delay_s: float = 0.05  # off-command -> start of tail-off [est.]
    buildup_tau_s: float = 0.20  # first-order time constant while on (0.1-0.3 s) [est.]
    tailoff_tau_s: float = 0.15  # first-order time constant of the tail-off [est.]
    tailoff_cutoff_frac: float = 1.0e-4  # tail-off ends (thrust -> 0) below this fraction of full thrust
    throttle_min: float = 0.5  # lowest throttle while on, fraction of full thrust
    throttle_max: float = 1.0  # highest throttle, fraction of full thrust
    throttle_rate_max_ps: float = 0.5  # throttle-rate limit [1/s] (0.5: 50 % -> 100 % in 1 s) [est.]
    thrust_bias_sigma_N: float = 20.0  # per-run thrust bias, 1-sigma, per engine [est.]
    thrust_scale_sigma: float = 0.01  # per-run scale-factor error, 1-sigma, per engine [-] [est.]
    misalignment_sigma_deg: float = 0.1  # per-run thrust-direction error, 1-sigma per cross axis [est.]
    isp_sigma_frac: float = 0.005  # per-run Isp error, 1-sigma, relative [est.]
    shape_tol_N: float = 10.0  # max deviation of the linear pieces from the analytic transient

    def __post_init__(self):
        p = "main_engine"
        _finite(
            (f"{p}.on_delay_s", self.on_delay_s),
            (f"{p}.off_delay_s", self.off_delay_s),
            (f"{p}.buildup_tau_s", self.buildup_tau_s),
            (f"{p}.tailoff_tau_s", self.tailoff_tau_s),
            (f"{p}.throttle_min", self.throttle_min),
            (f"{p}.throttle_max", self.throttle_max),
            (f"{p}.throttle_rate_max_ps", self.throttle_rate_max_ps),
            (f"{p}.thrust_bias_sigma_N", self.thrust_bias_sigma_N),
            (f"{p}.thrust_scale_sigma", self.thrust_scale_sigma),
            (f"{p}.misalignment_sigma_deg", self.misalignment_sigma_deg),
            (f"{p}.isp_sigma_frac", self.isp_sigma_frac),
            (f"{p}.shape_tol_N", self.shape_tol_N),
            (f"{p}.tailoff_cutoff_frac", self.tailoff_cutoff_frac),
        )
        _require(self.on_delay_s >= 0.0, f"{p}.on_delay_s", "must be >= 0")
        _require(self.off_delay_s >= 0.0, f"{p}.off_delay_s", "must be >= 0")
        _require(self.buildup_tau_s > 0.0, f"{p}.buildup_tau_s", "must be > 0")
        _require(self.tailoff_tau_s > 0.0, f"{p}.tailoff_tau_s", "must be > 0")
        _require(0.0 < self.tailoff_cutoff_frac < 0.1, f"{p}.tailoff_cutoff_frac", "must be in (0, 0.1)")
        _require(
            0.0 < self.throttle_min <= self.throttle_max <= 1.5,
            f"{p}.throttle_min",
            "need 0 < throttle_min <= throttle_max <= 1.5",
        )
        _require(self.throttle_rate_max_ps > 0.0, f"{p}.throttle_rate_max_ps", "must be > 0")
        for key in ("thrust_bias_sigma_N", "thrust_scale_sigma", "misalignment_sigma_deg", "isp_sigma_frac"):
            _require(getattr(self, key) >= 0.0, f"{p}.{key}", "must be >= 0")
        _require(self.shape_tol_N > 0.0, f"{p}.shape_tol_N", "must be > 0")
        _require(len(self.enabled) >= 1, f"{p}.enabled", "needs one entry per engine")


@dataclass(frozen=True)
class RcsParams:
    """Reaction control system: 24 on/off thrusters (geometry: vehicle.rcs_*, atlas_core/rcs_geometry.py)."""

    modulation: str = "pwm"  # "pwm": real on/off edges; "pam": equivalent average thrust
    min_impulse_bit_Ns: float = 5.0  # minimum impulse bit [N s] [est.]
    open_delay_s: float = 0.010  # on-edge command -> thrust on [est.]
    close_delay_s: float = 0.010  # off-edge command -> thrust off [est.]
    carry_subminimum: bool = True  # sub-minimum on-times are carried to the next cycle (else dropped)
    thrust_scale_sigma: float = 0.02  # per-run thrust error, 1-sigma, per thruster [-] [est.]
    misalignment_sigma_deg: float = 0.5  # per-run direction error, 1-sigma per cross axis [est.]

    def __post_init__(self):
        p = "rcs"
        _require(
            self.modulation in MODULATIONS, f"{p}.modulation", f"must be one of {MODULATIONS}, got {self.modulation!r}"
        )
        _finite(
            (f"{p}.min_impulse_bit_Ns", self.min_impulse_bit_Ns),
            (f"{p}.open_delay_s", self.open_delay_s),
            (f"{p}.close_delay_s", self.close_delay_s),
            (f"{p}.thrust_scale_sigma", self.thrust_scale_sigma),
            (f"{p}.misalignment_sigma_deg", self.misalignment_sigma_deg),
        )
        _require(self.min_impulse_bit_Ns >= 0.0, f"{p}.min_impulse_bit_Ns", "must be >= 0")
        _require(self.open_delay_s >= 0.0, f"{p}.open_delay_s", "must be >= 0")
        _require(self.close_delay_s >= 0.0, f"{p}.close_delay_s", "must be >= 0")
        _require(self.thrust_scale_sigma >= 0.0, f"{p}.thrust_scale_sigma", "must be >= 0")
        _require(self.misalignment_sigma_deg >= 0.0, f"{p}.misalignment_sigma_deg", "must be >= 0")


@dataclass(frozen=True)
class GaugingParams:
    """Propellant gauging: measured remaining propellant per tank."""

    main_noise_sigma_kg: float = 5.0  # per-sample noise, 1-sigma, per main tank [est.]
    main_bias_sigma_kg: float = 10.0  # per-run bias, 1-sigma, per main tank [est.]
    rcs_noise_sigma_kg: float = 1.0  # per-sample noise, 1-sigma, RCS tank [est.]
    rcs_bias_sigma_kg: float = 2.0  # per-run bias, 1-sigma, RCS tank [est.]

    def __post_init__(self):
        for key in ("main_noise_sigma_kg", "main_bias_sigma_kg", "rcs_noise_sigma_kg", "rcs_bias_sigma_kg"):
            v = getattr(self, key)
            _finite((f"gauging.{key}", v))
            _require(v >= 0.0, f"gauging.{key}", "must be >= 0")


@dataclass(frozen=True)
class Params:
    """Schema of ``modules.act.params``."""

    invalid_command_policy: str = "hold"  # "hold": keep the last valid command; "shutoff": engines off, RCS off
    main_engine: MainEngineParams = MainEngineParams()
    rcs: RcsParams = RcsParams()
    gauging: GaugingParams = GaugingParams()

    def __post_init__(self):
        _require(
            self.invalid_command_policy in POLICIES,
            "invalid_command_policy",
            f"must be one of {POLICIES}, got {self.invalid_command_policy!r}",
        )
