"""One decorator for every compiled kernel of atlas, and the record of compilations.

Purpose
    The per-step math of the models runs as numba-compiled kernels, cached on disk
    (``cache=True``, in ``NUMBA_CACHE_DIR``, which ``./atlas`` sets to ``.numba-cache``) so
    that no run compiles: ``./atlas`` warms the cache on first use and whenever a kernel
    source changes (``python -m atlas_sim.warmup``, guarded by a stamp over the files that
    define kernels).
Debugging
    ``NUMBA_DISABLE_JIT=1 ./atlas run ...`` (or ``./atlas test ...``) runs the very same
    kernel sources as plain Python (numba returns the undecorated function), so a model can
    be stepped with pdb.
Assumptions
    Kernels take and return scalars and preallocated numpy arrays (float64 or int64, C order)
    and write their results into output buffers: no allocation in the loop. Python entries
    coerce their arguments to those types, so every kernel is compiled for one set of types.
"""

from __future__ import annotations

import numba

from atlas_core import kernelcache

kernelcache.install()


def kernel(fn=None, **options):
    """``numba.njit`` with atlas's defaults: cached, no GIL, no fastmath, IEEE float semantics.

    The cache is keyed on the kernel's own source and its callees' (``atlas_core.kernelcache``).

    ``error_model="numpy"``: a float division by zero gives inf or nan as in numpy (no
    ZeroDivisionError check on every division). Use as ``@kernel`` or ``@kernel(inline="always")``.
    """
    options.setdefault("cache", True)
    options.setdefault("nogil", True)
    options.setdefault("error_model", "numpy")
    options.setdefault("no_cfunc_wrapper", True)  # never called as a C function: its wrapper only costs compile time
    if fn is None:
        return lambda f: kernel(f, **options)
    kernelcache.mark(fn)
    d = numba.njit(**options)(fn)
    kernelcache.register(d)
    return d


count_compilations = kernelcache.count_compilations
CompileCounter = kernelcache.CompileCounter
