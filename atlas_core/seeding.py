"""Independent, named random streams derived from one run seed.

``stream(seed, "sen", "imu")`` always gives the same generator for the same names, and
changing one stream's use never changes another's draws (each is its own SeedSequence
branch, keyed by a stable hash of the names).
"""

from __future__ import annotations

import zlib

import numpy as np


def stream_key(*names: str) -> list[int]:
    return [zlib.crc32(n.encode()) for n in names]


def stream(seed: int, *names: str) -> np.random.Generator:
    """A numpy Generator for the stream ``names`` of run ``seed``."""
    ss = np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(stream_key(*names)))
    return np.random.Generator(np.random.PCG64(ss))
