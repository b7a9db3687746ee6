"""Typed parameters of the DKE module: the schema of ``modules.<name>.params``.

Built with ``atlas_core.config.build(Params, mapping, f"modules.{ctx.name}.params")``;
every key has a default, so an empty mapping gives the nominal full-fidelity model.
Units are in the key names and converted once, at load.
"""

from __future__ import annotations

from dataclasses import dataclass, field

GRAVITY_MODELS = ("point_mass", "j2", "sh")
INTEGRATORS = ("rk4", "dp5")


@dataclass(frozen=True)
class GravityParams:
    model: str = "sh"  # point_mass | j2 | sh
    degree: int = 8  # sh: truncation degree (2..20 with the shipped table)
    table: str = ""  # sh: coefficient CSV (a path, or a file name under atlas_dke/data);
    #     "" = grgm1200a_sha_deg20.csv
    sh_update_s: float = 1.0  # sh: the harmonics (n >= 2) are evaluated every sh_update_s at the
    #     CoM and at its straight-line prediction sh_update_s ahead, and
    #     interpolated linearly in time; 0 = at every integrator stage
    gravity_gradient_torque: bool = True

    def __post_init__(self):
        if self.model not in GRAVITY_MODELS:
            raise ValueError(f"model: {self.model!r} not one of {GRAVITY_MODELS}")
        if self.sh_update_s < 0.0:
            raise ValueError("sh_update_s: must be >= 0")
        if self.model == "sh" and not 2 <= self.degree <= 60:
            raise ValueError(f"degree: {self.degree} outside 2..60")


@dataclass(frozen=True)
class IntegratorParams:
    method: str = "rk4"  # rk4 | dp5 (Dormand-Prince 5th order, fixed step)
    max_step_s: float = 0.125  # longest sub-step; the DKE period is split at every profile segment
    # boundary (exact at every edge) and into equal sub-steps no longer
    # than this
    short_piece_s: float = 0.02  # segments shorter than this use Heun's 2nd-order step (exact
    #   impulse of the linear forcing) instead of the main method; 0 = never

    def __post_init__(self):
        if self.method not in INTEGRATORS:
            raise ValueError(f"method: {self.method!r} not one of {INTEGRATORS}")
        if not self.max_step_s > 0.0:
            raise ValueError("max_step_s: must be > 0")
        if self.short_piece_s < 0.0:
            raise ValueError("short_piece_s: must be >= 0")


@dataclass(frozen=True)
class SloshParams:
    enabled: bool = True
    damping_ratio: float = 0.01  # zeta of every mode (baffled tanks, REFERENCE.md)
    amplitude_max_m: float = 0.35  # slosh_limit event when a mode's displacement exceeds this
    initial_displacement_m: tuple[float, float] = (0.0, 0.0)  # (y_B, z_B) of every mode at t = 0


@dataclass(frozen=True)
class TerrainParams:
    height_map_file: str = ""  # "" = spherical Moon at the site height; else an .npz (a path, or a
    # file name under atlas_dke/data) with
    # east_m (nx,), north_m (ny,), height_m (ny, nx) [m] above
    # the site's reference sphere, bilinear, 0 outside the grid


@dataclass(frozen=True)
class TouchdownParams:
    v_vertical_max_mps: float = 1.5
    v_horizontal_max_mps: float = 0.5
    tilt_max_deg: float = 5.0
    rate_max_dps: float = 3.0
    tip_check: bool = True  # flag "tipped" from the energy criterion (events.py)


@dataclass(frozen=True)
class DispersionParams:
    """Offsets added to the nominal initial state (atlas_core.mission), in the site frame L."""

    dr_L_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dv_L_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dattitude_B_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rotation vector, body axes
    domega_B_dps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    dpropellant_kg: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Params:
    mass_update_kg: float = 2.0  # centre of mass, inertia and slosh parameters are recomputed at the
    # start of a DKE step once this much propellant was drawn since the
    # last update (0 = every step); the total mass is always exact
    gravity: GravityParams = field(default_factory=GravityParams)
    integrator: IntegratorParams = field(default_factory=IntegratorParams)
    slosh: SloshParams = field(default_factory=SloshParams)
    terrain: TerrainParams = field(default_factory=TerrainParams)
    touchdown: TouchdownParams = field(default_factory=TouchdownParams)
    dispersion: DispersionParams = field(default_factory=DispersionParams)
