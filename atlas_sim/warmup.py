"""Compile and cache every kernel of atlas once, so that no run, node or test compiles.

Purpose
    ``./atlas`` runs ``python -m atlas_sim.warmup`` on first use and whenever a file that
    defines kernels changes (a stamp over the names, sizes and times of the files that define kernels, the numba
    cache being keyed on the same), after clearing the kernel cache (a kernel that inlines
    another file's kernel is not invalidated by numba when that file changes). It exercises
    every kernel with the types production uses:
    - composed runs of ``scenarios/terminal.yaml`` (to the end) and of the first seconds of
      ``nominal.yaml`` and ``divert.yaml``;
    - each package's ``<package>.warmup.run()`` where it exists, for the kernels that those
      runs do not reach (other options, Python entries the tests call).
Usage
    ``python -m atlas_sim.warmup [--quiet]``; prints the number of kernels compiled and the time.
Limitations
    A kernel reached only by a code path that neither the runs nor a package hook exercise
    compiles (once, then cached) when first used.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PACKAGES = ("atlas_core", "atlas_dke", "atlas_sen", "atlas_act", "atlas_gnc", "atlas_io")
RUNS = (("terminal.yaml", None), ("nominal.yaml", 4.0), ("divert.yaml", 4.0))


def scenario(name: str, t_max_s: float | None = None, periods_s: dict | None = None):
    """scenarios/<name> loaded with an optional shorter t_max_s and module periods overridden."""
    from atlas_sim.scenario import parse, read_yaml_mapping
    path = os.path.join(ROOT, "scenarios", name)
    raw = dict(read_yaml_mapping(path))
    if t_max_s is not None:
        raw["t_max_s"] = t_max_s
    if periods_s:
        mods = {k: dict(v or {}) for k, v in raw["modules"].items()}
        for k, p in periods_s.items():
            mods[k]["period_s"] = p
        raw["modules"] = mods
    return parse(raw, path)


def run(quiet: bool = False) -> int:
    from atlas_core.jit import count_compilations
    from atlas_sim.composed import run_composed
    counter = count_compilations()
    t0, c0 = time.perf_counter(), time.process_time()
    failures = []
    with tempfile.TemporaryDirectory(prefix="atlas-warmup-") as tmp:
        for i, (name, t_max) in enumerate(RUNS):
            try:
                run_composed(scenario(name, t_max), os.path.join(tmp, f"run{i}"))
            except Exception as exc:  # noqa: BLE001 - report, warm the rest
                failures.append(f"{name}: {type(exc).__name__}: {exc}")
    for pkg in PACKAGES:
        try:
            mod = importlib.import_module(f"{pkg}.warmup")
        except ModuleNotFoundError as exc:
            if exc.name != f"{pkg}.warmup":
                failures.append(f"{pkg}.warmup: {exc}")
            continue
        fn = getattr(mod, "run", None)
        if fn is None:
            continue
        try:
            fn()
        except Exception as exc:  # noqa: BLE001
            failures.append(f"{pkg}.warmup: {type(exc).__name__}: {exc}")
    if not quiet:
        print(f"atlas: compiled and cached {len(counter.names)} kernels in {time.perf_counter() - t0:.1f} s "
              f"({time.process_time() - c0:.1f} s CPU)", file=sys.stderr)
    for f in failures:
        print(f"atlas: warm-up: {f}", file=sys.stderr)
    return 1 if failures else 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.warmup")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    return run(args.quiet)


if __name__ == "__main__":
    raise SystemExit(main())
