"""The vehicle description shared by DKE, ACT and GNC (scenario key ``vehicle:``).

Argonaut-class Lunar Descent Element, public figures plus engineering estimates
(../REFERENCE.md). Body frame B: origin at the centre of the main-engine mounting
plane, +x_B the thrust direction (up when landed), y_B and z_B lateral.

Every figure is a scenario parameter; the defaults give a ~9.9 t vehicle at the start
of the descent (5.0 t dry with payload, 4 x 1150 kg main propellant, 300 kg RCS).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from atlas_sim.config import build


def _tank_positions() -> tuple[tuple[float, float, float], ...]:
    return ((1.2, 1.0, 0.0), (1.2, 0.0, 1.0), (1.2, -1.0, 0.0), (1.2, 0.0, -1.0))


def _engine_positions() -> tuple[tuple[float, float, float], ...]:
    # three engines on a 0.5 m circle in the mounting plane, 120 deg apart
    return ((0.0, 0.5, 0.0), (0.0, -0.25, 0.4330127018922193), (0.0, -0.25, -0.4330127018922193))


def _feet() -> tuple[tuple[float, float, float], ...]:
    a = 2.5 * 0.7071067811865476
    return ((-1.5, a, a), (-1.5, -a, a), (-1.5, -a, -a), (-1.5, a, -a))


@dataclass(frozen=True)
class Vehicle:
    dry_mass_kg: float = 5000.0
    dry_com_B_m: tuple[float, float, float] = (1.4, 0.0, 0.0)
    dry_inertia_B_kgm2: tuple[float, float, float] = (9000.0, 7000.0, 7000.0)   # principal, about the dry CoM
    main_tank_positions_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_tank_positions)
    main_tank_radius_m: float = 0.7
    main_propellant_kg: tuple[float, float, float, float] = (1150.0, 1150.0, 1150.0, 1150.0)
    propellant_density_kgpm3: float = 1150.0
    rcs_tank_position_B_m: tuple[float, float, float] = (1.6, 0.0, 0.0)
    rcs_propellant_kg: float = 300.0
    engine_positions_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_engine_positions)
    engine_direction_B: tuple[float, float, float] = (1.0, 0.0, 0.0)    # thrust force direction on the body
    engine_thrust_max_N: float = 6000.0
    engine_isp_s: float = 320.0
    rcs_thrust_N: float = 220.0
    rcs_isp_s: float = 220.0
    feet_B_m: tuple[tuple[float, float, float], ...] = field(default_factory=_feet)   # leg foot points

    @property
    def n_tanks(self) -> int:
        """Main-engine tanks plus the RCS tank."""
        return len(self.main_tank_positions_B_m) + 1


def vehicle_from(mapping, path: str = "vehicle") -> Vehicle:
    return build(Vehicle, mapping, path)
