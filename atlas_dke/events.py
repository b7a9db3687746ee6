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


def illinois(g, a: float, b: float, ga: float, gb: float, tol: float = 1e-9, itmax: int = 60):
    """Root of g in [a, b] with g(a) > 0 >= g(b) (Illinois false position). Returns (t, g(t))."""
    side = 0
    t, gt = b, gb
    for _ in range(itmax):
        t = (a * gb - b * ga) / (gb - ga) if gb != ga else 0.5 * (a + b)
        if not (a < t < b):
            t = 0.5 * (a + b)
        gt = g(t)
        if gt > 0.0:
            a, ga = t, gt
            if side == -1:
                gb *= 0.5
            side = -1
        else:
            b, gb = t, gt
            if side == 1:
                ga *= 0.5
            side = 1
        if b - a < tol:
            break
    return b, gb


def tip_over(mass_kg: float, inertia_pivot_kgm2: float, v_h_mps: float, rate_radps: float,
             tilt_rad: float, r_foot_m: float, h_com_m: float, g_mps2: float) -> bool:
    """Energy tip-over criterion (see module docstring)."""
    phi_s = math.atan2(r_foot_m, h_com_m)
    if tilt_rad >= phi_s:
        return True
    d = math.hypot(r_foot_m, h_com_m)
    barrier = mass_kg * g_mps2 * d * (1.0 - math.cos(phi_s - tilt_rad))
    kinetic = 0.5 * mass_kg * v_h_mps ** 2 + 0.5 * inertia_pivot_kgm2 * rate_radps ** 2
    return kinetic > barrier


def classify(v_vertical: float, v_horizontal: float, tilt_deg: float, rate_dps: float, limits,
             tipped: bool) -> str:
    """Outcome of a touchdown: landed | tipped | crashed.

    landed: within every limit (the energy criterion cannot flag such a touchdown);
    crashed: the vertical speed exceeds its limit (the gear fails before any tipping);
    tipped: otherwise, if the tip-over criterion flags it; else crashed.
    """
    ok = (abs(v_vertical) <= limits.v_vertical_max_mps and v_horizontal <= limits.v_horizontal_max_mps
          and tilt_deg <= limits.tilt_max_deg and rate_dps <= limits.rate_max_dps)
    if ok and not tipped:
        return "landed"
    if abs(v_vertical) > limits.v_vertical_max_mps:
        return "crashed"
    return "tipped" if tipped else "crashed"
