"""Mission schema and the nominal initial state of the descent.

Purpose
    ``initial_state(mission, site, vehicle)`` gives the state at t = 0 (periselene of the
    descent orbit), used by DKE as truth (plus its dispersions) and by GNC as its nominal
    initial estimate.
Assumptions
    Keplerian orbit about a spherical Moon of mean radius (atlas_core.frames); the start is
    the periselene. The orbit plane contains the site as it will be at ``site_arrival_s``
    (the Moon turns ~0.14 deg in 900 s) and the ground track crosses it with heading
    ``approach_azimuth_deg`` (from north, toward east); the start lies
    ``site_downrange_deg`` of arc before the site along the track.
    Attitude: +x_B opposite the Moon-relative velocity (retrograde, braking), +y_B along
    the orbit normal r x v, +z_B completes the triad (toward nadir): ``retrograde``; or
    rolled 180 deg about x_B, +z_B toward zenith so that a camera on -z_B sees the ground
    (``retrograde_z_up``). Rate: zero relative to
    the local horizontal frame (``rate_frame: local_horizontal``) or to I (``inertial``).
Limitations
    Only retrograde initial attitudes; dispersions are DKE parameters, not mission keys.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar
from collections.abc import Mapping

import numpy as np

from atlas_core.config import NON_NEGATIVE, POSITIVE, Limit, build


@dataclass(frozen=True)
class Mission:
    """Schema of the scenario key ``mission:``."""

    periselene_alt_m: float = 30000.0  # above the mean radius 1737.4 km
    aposelene_alt_m: float = 100000.0
    site_downrange_deg: float = 15.0  # arc from the start (periselene) to the site
    approach_azimuth_deg: float = 90.0  # ground-track heading over the site, from north
    site_arrival_s: float = 900.0  # when the orbit plane must contain the site
    attitude: str = "retrograde"  # retrograde (+z_B nadir) | retrograde_z_up (+z_B zenith)
    rate_frame: str = "local_horizontal"  # local_horizontal | inertial

    #: ranges checked by atlas_core.config.build (every figure is also finite)
    LIMITS: ClassVar[Mapping[str, Limit]] = {
        "periselene_alt_m": POSITIVE,
        "aposelene_alt_m": POSITIVE,
        "site_downrange_deg": Limit(ge=-360.0, le=360.0),
        "approach_azimuth_deg": Limit(ge=-360.0, le=360.0),
        "site_arrival_s": NON_NEGATIVE,
    }

    def __post_init__(self):
        if self.attitude not in ("retrograde", "retrograde_z_up"):
            raise ValueError(f"attitude: {self.attitude!r} not retrograde | retrograde_z_up")
        if self.rate_frame not in ("local_horizontal", "inertial"):
            raise ValueError(f"rate_frame: {self.rate_frame!r} not local_horizontal | inertial")
        if self.aposelene_alt_m < self.periselene_alt_m:
            raise ValueError("aposelene_alt_m: below periselene_alt_m")


def mission_from(mapping: Mapping[str, Any] | Mission | None, path: str = "mission") -> Mission:
    """Build :class:`Mission` from a mapping (errors name ``path.key``)."""
    if isinstance(mapping, Mission):
        return mapping
    return build(Mission, mapping or {}, path)


def initial_state(mission, site, vehicle=None):
    """Nominal initial state at t = 0.

    Parameters
    ----------
    mission : Mapping or Mission
        Scenario key ``mission:`` (see :class:`Mission`).
    site : Mapping with lat_deg, lon_deg, height_m, or atlas_core.frames.Site
    vehicle : atlas_core.vehicle.Vehicle, optional (unused; kept for the contract)

    Returns
    -------
    r_BI_I_m : (3,) position of the body origin, I [m]
    v_BI_I_mps : (3,) inertial velocity, I [m/s]
    q_IB : (4,) attitude, scalar first
    omega_BI_B_radps : (3,) body rate relative to I, in B [rad/s]
    """
    from atlas_core import frames  # here, not at the top: validating a scenario (its Mission) compiles nothing

    ms = mission_from(mission)
    if isinstance(site, frames.Site):
        lat, lon = site.lat_deg, site.lon_deg
    else:
        lat, lon = float(site["lat_deg"]), float(site["lon_deg"])
    mu = frames.MU_MOON_M3PS2
    R = frames.R_MOON_MEAN_M
    C_IM = frames.C_IM(ms.site_arrival_s)
    s_hat = C_IM @ frames.site_position_M(lat, lon, 0.0)
    s_hat = s_hat / np.linalg.norm(s_hat)
    C_ML = frames.C_ML(lat, lon)
    az = math.radians(ms.approach_azimuth_deg)
    d_hat = C_IM @ (math.sin(az) * C_ML[:, 0] + math.cos(az) * C_ML[:, 1])
    h_hat = np.cross(s_hat, d_hat)
    h_hat /= np.linalg.norm(h_hat)
    D = math.radians(ms.site_downrange_deg)
    r_hat = math.cos(D) * s_hat - math.sin(D) * np.cross(h_hat, s_hat)
    t_hat = np.cross(h_hat, r_hat)
    rp = R + ms.periselene_alt_m
    ra = R + ms.aposelene_alt_m
    a = 0.5 * (rp + ra)
    vp = math.sqrt(mu * (2.0 / rp - 1.0 / a))
    r = rp * r_hat
    v = vp * t_hat
    omega_I = np.array([0.0, 0.0, frames.OMEGA_MOON_RADPS])
    v_rel = v - np.cross(omega_I, r)
    x_B = -v_rel / np.linalg.norm(v_rel)
    y_B = h_hat - (h_hat @ x_B) * x_B
    y_B /= np.linalg.norm(y_B)
    if ms.attitude == "retrograde_z_up":
        y_B = -y_B
    z_B = np.cross(x_B, y_B)
    q_IB = frames.dcm_to_quat(np.column_stack([x_B, y_B, z_B]))
    if ms.rate_frame == "local_horizontal":
        w_orb = vp / rp
        omega_B = np.column_stack([x_B, y_B, z_B]).T @ (w_orb * h_hat)
    else:
        omega_B = np.zeros(3)
    return r, v, q_IB, omega_B
