"""Stability-margin requirements as data: the ``margins:`` key of a scenario or campaign.

Kept free of heavy imports: scenario validation builds it before anything starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from atlas_core.config import ConfigError, build


@dataclass(frozen=True)
class Requirements:
    """Margin requirements of every loop (defaults: 6 dB, 30 deg)."""

    gain_margin_min_db: float = 6.0  # upward, and downward (as -value) when the loop has one
    phase_margin_min_deg: float = 30.0
    delay_margin_min_s: float = 0.0

    def __post_init__(self):
        for key in ("gain_margin_min_db", "phase_margin_min_deg", "delay_margin_min_s"):
            v = getattr(self, key)
            if not math.isfinite(v) or v < 0.0:
                raise ConfigError(f"margins.{key}: must be a finite number >= 0, got {v!r}")
        if self.phase_margin_min_deg >= 180.0:
            raise ConfigError(f"margins.phase_margin_min_deg: must be below 180, got {self.phase_margin_min_deg!r}")


def requirements_from(raw, path: str = "margins") -> Requirements:
    """Requirements from a ``margins:`` mapping (None: the defaults)."""
    return build(Requirements, dict(raw or {}), path)
