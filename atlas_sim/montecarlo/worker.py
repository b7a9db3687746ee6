"""Dask worker preload of a local campaign cluster (``LocalCluster(preload=[...])``).

Purpose
    Runs once in every worker process when it starts, before any run:

    - ignores SIGINT: Ctrl-C in a terminal reaches the whole process group, but the
      client alone decides what an interrupt does (it writes what finished and closes
      the cluster), so workers print no traceback;
    - imports the composed runner and the four model packages, and loads their kernels from
      the cache (never compiling), so the first run of a worker does not pay for them;
    - removes scratch directories left by worker processes that no longer exist
      (a worker killed mid-run cannot clean up after itself).

Run it on the workers of an existing cluster with ``dask worker --preload
atlas_sim.montecarlo.worker`` (optional there: the task imports what it needs).
"""

from __future__ import annotations

import glob
import os
import shutil
import signal


def _clean_stale_scratch() -> None:
    for base in ("/dev/shm", "/tmp"):
        for d in glob.glob(os.path.join(base, "atlas-mc-*")):
            try:
                pid = int(d.rsplit("-", 1)[1])
            except ValueError:
                continue
            if pid != os.getpid() and not os.path.exists(f"/proc/{pid}"):
                shutil.rmtree(d, ignore_errors=True)


def dask_setup(worker=None) -> None:
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread of the worker process
        pass
    _clean_stale_scratch()
    import atlas_sim.modes.composed  # noqa: F401

    for mod in ("atlas_dke.module", "atlas_sen.module", "atlas_gnc.module", "atlas_act.module"):
        try:
            __import__(mod)
        except ImportError:  # a worker of a cluster without every package: the task will say
            pass
    from atlas_core import kernelcache

    kernelcache.load_cached()


def dask_teardown(worker=None) -> None:
    from atlas_sim.montecarlo.runner import scratch_root

    shutil.rmtree(scratch_root(), ignore_errors=True)
