"""Compile and cache every kernel of atlas once, so that no run, node or test compiles.

Purpose
    ``./atlas`` runs ``python -m atlas_sim.warmup`` on first use and whenever a source file of
    the model packages changes (a stamp over their names, sizes and times). Each kernel's cache
    is keyed on its own source and its callees' (``atlas_core.kernelcache``), so the warm-up
    first compiles again only the stale kernels, for the signatures their cache index lists,
    callees before callers, over two processes. When a kernel was never compiled (a fresh
    clone, a new kernel), it then exercises every kernel with the types production uses:
    - composed runs of ``scenarios/terminal.yaml`` (to the end) and of the first seconds of
      ``nominal.yaml`` and ``divert.yaml``;
    - each package's ``<package>.warmup.run()`` where it exists, for the kernels that those
      runs do not reach (other options, Python entries the tests call).
Usage
    ``python -m atlas_sim.warmup [--quiet] [--jobs N] [--full]``; prints the number of kernels
    compiled, the time and what was stale.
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
    from atlas_sim.run.scenario import parse, read_yaml_mapping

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


def _children_cpu_s() -> float:
    r = os.times()
    return r.children_user + r.children_system


def run(quiet: bool = False, jobs: int = 2, full: bool = False) -> int:
    from atlas_core import kernelcache
    from atlas_core.jit import count_compilations

    counter = count_compilations()
    t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu_s()
    state = kernelcache.scan()
    # stale kernels again for the signatures of their index; new ones for those of the list
    listed = kernelcache.read_signatures()
    todo = dict(state["stale"])
    todo.update({n: listed[n] for n in state["missing"] + state["inline"] if listed.get(n)})
    done, failures = kernelcache.compile_stale(todo, jobs)
    unlisted = [n for n in state["missing"] if n not in listed]
    flown = full or bool(unlisted) or bool(failures)
    unreached = state["unreached"]
    if flown:
        failures += fly()
        unreached = kernelcache.note_unreached()
        if kernelcache.write_signatures() and not quiet:
            print(
                f"atlas: kernel signature list updated ({os.path.relpath(kernelcache.SIGNATURES, ROOT)})",
                file=sys.stderr,
            )
    kernelcache.save_stamps()  # the next processes read no kernel source to find their stamps
    n = done + len(counter.names)
    if not quiet:
        what = (
            f"{len(state['stale'])} stale, {len(state['missing'])} new, {len(state['fresh'])} fresh"
            + (f"; warm-up runs flown ({len(unlisted)} kernels without listed signatures)" if flown else "")
            + (f"; {len(unreached)} reached by no warm-up run: {', '.join(unreached)}" if unreached else "")
        )
        print(
            f"atlas: compiled and cached {n} kernels in {time.perf_counter() - t0:.1f} s "
            f"({time.process_time() - c0 + _children_cpu_s() - k0:.1f} s CPU; {what})",
            file=sys.stderr,
        )
    for f in failures:
        print(f"atlas: warm-up: {f}", file=sys.stderr)
    return 1 if failures else 0


def fly() -> list[str]:
    """The warm-up runs and the packages' hooks; returns the failures."""
    from atlas_sim.modes.composed import run_composed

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
    return failures


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m atlas_sim.warmup")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--jobs", type=int, default=2, help="processes compiling stale kernels (default 2)")
    ap.add_argument("--full", action="store_true", help="fly the warm-up runs even when no kernel is new")
    args = ap.parse_args(argv)
    return run(args.quiet, args.jobs, args.full)


if __name__ == "__main__":
    raise SystemExit(main())
