"""One decorator for every compiled kernel of atlas.

Purpose
    The per-step math of the models runs as numba-compiled kernels, cached on disk
    (``cache=True``) so that no run compiles: ``./atlas`` warms the cache on first use.
Debugging
    ``NUMBA_DISABLE_JIT=1 ./atlas run ...`` runs the very same kernel sources as plain
    Python (numba returns the undecorated function), so a model can be stepped with pdb.
Assumptions
    Kernels take and return scalars and preallocated numpy arrays (float64, C order) and
    write their results into output buffers: no allocation in the loop.
"""
from __future__ import annotations

import numba


def kernel(fn=None, **options):
    """``numba.njit`` with atlas's defaults: cached, no GIL, no fastmath (IEEE results).

    Use as ``@kernel`` or ``@kernel(inline="always")``.
    """
    options.setdefault("cache", True)
    options.setdefault("nogil", True)
    if fn is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(fn)
