"""The vehicle description shared by DKE, ACT and GNC (scenario key ``vehicle:``).

Argonaut-class Lunar Descent Element, public figures plus engineering estimates
(../REFERENCE.md). Body frame B: origin at the centre of the main-engine mounting
plane, +x_B the thrust direction (up when landed), y_B and z_B lateral.

Every figure is a scenario parameter; the defaults give a ~8.8 t vehicle at the start
of the descent (3.7 t dry with a light payload, 4 x 1200 kg main propellant, 300 kg RCS),
the one the scenarios fly: a 5 t dry vehicle lacks the ~2000 m/s of delta-v the descent
from the 30 km periselene needs at Isp 320 s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar
from collections.abc import Mapping

from atlas_core.config import NON_NEGATIVE, POSITIVE, Limit, build


def _tank_positions() -> tuple[tuple[float, float, float], ...]:
    return ((1.2, 1.0, 0.0), (1.2, 0.0, 1.0), (1.2, -1.0, 0.0), (1.2, 0.0, -1.0))


def _engine_positions() -> tuple[tuple[float, float, float], ...]:
    # three engines in a line across the mounting plane: after staging (S2) the outer pair
    # flies, and its thrust passes through the centre line (a triangle's pair would put the
    # thrust 0.25 m off the CoM, more torque than the RCS can hold)
    return ((0.0, 0.6, 0.0), (0.0, 0.0, 0.0), (0.0, -0.6, 0.0))


def _feet() -> tuple[tuple[float, float, float], ...]:
    a = 2.5 * 0.7071067811865476
    return ((-1.5, a, a), (-1.5, -a, a), (-1.5, -a, -a), (-1.5, a, -a))


@dataclass(frozen=True)
class Vehicle:
    dry_mass_kg: float = 3700.0
    dry_com_B_m: tuple[float, float, float] = (1.4, 0.0, 0.0)
    dry_inertia_B_kgm2: tuple[float, float, float] = (9000.0, 7000.0, 7000.0)  # principal, about the dry CoM
    main_tank_positions_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_tank_positions)
    main_tank_radius_m: float = 0.7
    main_propellant_kg: tuple[float, float, float, float] = (1200.0, 1200.0, 1200.0, 1200.0)
    propellant_density_kgpm3: float = 1150.0
    rcs_tank_position_B_m: tuple[float, float, float] = (1.6, 0.0, 0.0)
    rcs_propellant_kg: float = 300.0
    engine_positions_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_engine_positions)
    engine_direction_B: tuple[float, float, float] = (1.0, 0.0, 0.0)  # thrust force direction on the body
    engine_thrust_max_N: float = 6000.0
    engine_isp_s: float = 320.0
    rcs_thrust_N: float = 220.0
    rcs_isp_s: float = 220.0
    rcs_radius_m: float = 2.0  # RCS cluster distance from the x_B axis (rcs_geometry.py)
    rcs_x_low_m: float = 0.3  # x_B of the lower RCS clusters (below the CoM)
    rcs_x_high_m: float = 2.5  # x_B of the upper RCS clusters (above the CoM)
    feet_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_feet)  # leg foot points

    #: ranges checked by atlas_core.config.build (every figure is also finite)
    LIMITS: ClassVar[Mapping[str, Limit]] = {
        "dry_mass_kg": POSITIVE,
        "dry_inertia_B_kgm2": POSITIVE,
        "main_tank_radius_m": POSITIVE,
        "main_propellant_kg": NON_NEGATIVE,
        "propellant_density_kgpm3": POSITIVE,
        "rcs_propellant_kg": NON_NEGATIVE,
        "engine_thrust_max_N": POSITIVE,
        "engine_isp_s": POSITIVE,
        "rcs_thrust_N": POSITIVE,
        "rcs_isp_s": POSITIVE,
        "rcs_radius_m": POSITIVE,
    }

    def rcs_layout(self):
        """Positions r_B_m (24, 3) [m] and force directions d_B (24, 3) of the RCS thrusters."""
        from atlas_core.rcs_geometry import thruster_layout

        return thruster_layout(self.rcs_radius_m, self.rcs_x_low_m, self.rcs_x_high_m)

    @property
    def n_tanks(self) -> int:
        """Main-engine tanks plus the RCS tank."""
        return len(self.main_tank_positions_B_m) + 1


def vehicle_from(mapping, path: str = "vehicle") -> Vehicle:
    return build(Vehicle, mapping, path)
