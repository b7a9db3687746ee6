"""Random draws of one sensor stream, taken in order from a preallocated block.

Purpose
    The sensor kernels (atlas_core.jit) do no random draws themselves: numba's own
    generator would not reproduce numpy's streams, and with ``NUMBA_DISABLE_JIT=1`` the
    same run must give the same numbers. Each sensor draws from its numpy Generator in
    blocks into a preallocated buffer and hands the kernel the buffer and a start index.
Assumptions
    A block is refilled when the next request does not fit in what is left; the unused
    rest is dropped. For requests of a fixed size that divides the block (1, 4 or 12 of
    4096) nothing is dropped and the numbers are exactly those of one draw per call.
"""

from __future__ import annotations

import numpy as np

BLOCK = 4096


class NormalBlock:
    """Standard normal draws of ``rng``: ``take(n)`` gives the start index of n fresh values in ``buf``."""

    def __init__(self, rng: np.random.Generator, size: int = BLOCK):
        self.rng = rng
        self.buf = np.empty(size)
        self.k = size  # empty: the first take fills it

    def _fill(self) -> None:
        self.rng.standard_normal(out=self.buf)

    def take(self, n: int) -> int:
        k = self.k
        if k + n > self.buf.shape[0]:
            self._fill()
            k = 0
        self.k = k + n
        return k


class UniformBlock(NormalBlock):
    """Uniform [0, 1) draws of ``rng``, as NormalBlock."""

    def _fill(self) -> None:
        self.rng.random(out=self.buf)
