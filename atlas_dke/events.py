"""Terminal events: touchdown (first foot on the terrain), slosh limit; touchdown outcome.

Purpose
    Event functions g(t, x) that cross zero at the event, a bracketing root finder, and
    the touchdown classification (landed / tipped / crashed).
Assumptions
    A foot touches when its height above the terrain reaches zero. Tilt is the angle
    between +x_B and the local up of the site frame L. Tip-over criterion (energy): the
    vehicle pivots about the downhill foot; it tips if its kinetic energy about that foot
    (horizontal translation plus rotation) exceeds the potential-energy barrier
    m g d (1 - cos(phi_s - tilt)), d the distance from the CoM to the foot circle's rim and
    phi_s = atan(r_foot / h_com) the static tip angle, or if tilt >= phi_s.
Limitations
    No leg stroke or contact dynamics: the run ends at first contact.
"""

from __future__ import annotations

import math


from atlas_core import frames
from atlas_core.jit import kernel
from atlas_dke.dynamics import I_SLOSH, N_MODES
from atlas_dke.terrain import altitude_I_k

NO_EVENT, TOUCHDOWN, SLOSH_LIMIT, DEPLETED = 0, 1, 2, 3
EVENT_KINDS = {TOUCHDOWN: "touchdown", SLOSH_LIMIT: "slosh_limit", DEPLETED: "propellant_depleted"}
BR_A, BR_B, BR_GA, BR_GB, BR_SIDE = 0, 1, 2, 3, 4


# ---------------------------------------------------------------------- root finding
@kernel
def illinois_init(br, a, b, ga, gb):
    """Bracket br (5,) = [a, b, g(a), g(b), side] with g(a) > 0 >= g(b)."""
    br[BR_A], br[BR_B], br[BR_GA], br[BR_GB], br[BR_SIDE] = a, b, ga, gb, 0.0


@kernel
def illinois_next(br):
    """The next abscissa to evaluate (false position, bisection when it leaves the bracket)."""
    a, b, ga, gb = br[BR_A], br[BR_B], br[BR_GA], br[BR_GB]
    t = (a * gb - b * ga) / (gb - ga) if gb != ga else 0.5 * (a + b)
    if not (a < t < b):
        t = 0.5 * (a + b)
    return t


@kernel
def illinois_update(br, t, gt, tol):
    """Shrink the bracket with g(t) = gt (Illinois weighting); True once it is narrower than tol."""
    if gt > 0.0:
        br[BR_A], br[BR_GA] = t, gt
        if br[BR_SIDE] == -1.0:
            br[BR_GB] *= 0.5
        br[BR_SIDE] = -1.0
    else:
        br[BR_B], br[BR_GB] = t, gt
        if br[BR_SIDE] == 1.0:
            br[BR_GA] *= 0.5
        br[BR_SIDE] = 1.0
    return br[BR_B] - br[BR_A] < tol


# ---------------------------------------------------------------------- event functions
@kernel
def touch_value(t, x, feet, foot_reach, omega, TP, E, N, H, C):
    """Lowest foot height above the terrain [m] (C: (3, 3) work array)."""
    r0, r1, r2 = x[0], x[1], x[2]
    alt = altitude_I_k(t, r0, r1, r2, omega, TP, E, N, H)
    if alt > foot_reach + 200.0:
        return alt - foot_reach
    frames.dcm_to(x[6:10], C)
    best = math.inf
    for k in range(feet.shape[0]):
        fx, fy, fz = feet[k, 0], feet[k, 1], feet[k, 2]
        px = r0 + C[0, 0] * fx + C[0, 1] * fy + C[0, 2] * fz
        py = r1 + C[1, 0] * fx + C[1, 1] * fy + C[1, 2] * fz
        pz = r2 + C[2, 0] * fx + C[2, 1] * fy + C[2, 2] * fz
        h = altitude_I_k(t, px, py, pz, omega, TP, E, N, H)
        if h < best:
            best = h
    return best


@kernel
def slosh_amplitude2(x):
    """Largest squared lateral displacement of the slosh modes [m^2]."""
    amp = 0.0
    for k in range(N_MODES):
        i = I_SLOSH + 4 * k
        a = x[i] * x[i] + x[i + 1] * x[i + 1]
        if a > amp:
            amp = a
    return amp


@kernel
def event_value(kind, t, x, amp_max, feet, foot_reach, omega, TP, E, N, H, C):
    """g(t, x) of the event ``kind``: positive before, <= 0 at and after it."""
    if kind == TOUCHDOWN:
        return touch_value(t, x, feet, foot_reach, omega, TP, E, N, H, C)
    return amp_max - math.sqrt(slosh_amplitude2(x))


@kernel
def event_check(t, x, slosh_check, amp_max, feet, foot_reach, omega, TP, E, N, H, C):
    """The terminal event reached at (t, x) (TOUCHDOWN, SLOSH_LIMIT) or NO_EVENT."""
    if feet.shape[0] > 0 and touch_value(t, x, feet, foot_reach, omega, TP, E, N, H, C) <= 0.0:
        return TOUCHDOWN
    if slosh_check and slosh_amplitude2(x) > amp_max * amp_max:
        return SLOSH_LIMIT
    return NO_EVENT


# ---------------------------------------------------------------------- touchdown outcome
def tip_over(
    mass_kg: float,
    inertia_pivot_kgm2: float,
    v_h_mps: float,
    rate_radps: float,
    tilt_rad: float,
    r_foot_m: float,
    h_com_m: float,
    g_mps2: float,
) -> bool:
    """Energy tip-over criterion (see module docstring)."""
    phi_s = math.atan2(r_foot_m, h_com_m)
    if tilt_rad >= phi_s:
        return True
    d = math.hypot(r_foot_m, h_com_m)
    barrier = mass_kg * g_mps2 * d * (1.0 - math.cos(phi_s - tilt_rad))
    kinetic = 0.5 * mass_kg * v_h_mps**2 + 0.5 * inertia_pivot_kgm2 * rate_radps**2
    return kinetic > barrier


def classify(v_vertical: float, v_horizontal: float, tilt_deg: float, rate_dps: float, limits, tipped: bool) -> str:
    """Outcome of a touchdown: landed | tipped | crashed.

    landed: within every limit (the energy criterion cannot flag such a touchdown);
    crashed: the vertical speed exceeds its limit (the gear fails before any tipping);
    tipped: otherwise, if the tip-over criterion flags it; else crashed.
    """
    ok = (
        abs(v_vertical) <= limits.v_vertical_max_mps
        and v_horizontal <= limits.v_horizontal_max_mps
        and tilt_deg <= limits.tilt_max_deg
        and rate_dps <= limits.rate_max_dps
    )
    if ok and not tipped:
        return "landed"
    if abs(v_vertical) > limits.v_vertical_max_mps:
        return "crashed"
    return "tipped" if tipped else "crashed"
