"""./atlas analyze BAG [--out DIR]: metrics.json, PNG plots and report.html of one run.

Works on any atlas bag (rosbag2, MCAP), whichever GNC flew: the message types come from
the bag; topics a candidate GNC does not publish (e.g. /atlas/gnc/telemetry) leave their
figures and plots out. The run directory's summary.json and timing.json (next to the
bag) are used when present. See atlas_sim.analysis for the pieces.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from atlas_sim.analysis import bagread, metrics as metrics_mod, plots as plots_mod, report
from atlas_sim.analysis.camera_nav import camera_nav, camera_nav_lines
from atlas_sim.analysis.camera_nav import plot as camera_nav_plot
from atlas_sim.analysis.faults import fault_timeline, timeline_lines


def _bag_dir(path: str) -> str:
    """Accept the bag directory, a run directory holding bag/, or the .mcap file."""
    path = os.path.abspath(path)
    if os.path.isfile(path):
        return os.path.dirname(path)
    if os.path.isdir(os.path.join(path, "bag")):
        return os.path.join(path, "bag")
    return path


def analyze_bag(bag_path: str, out_dir: str | None = None, plots: bool = True) -> dict:
    """Analyse one bag; write metrics.json, <plot>.png and report.html to ``out_dir``.

    Parameters
    ----------
    bag_path : str
        Bag directory, run directory or .mcap file.
    out_dir : str, optional
        Output directory (default: RUN_DIR/analysis next to the bag).
    plots : bool
        False: metrics.json only.

    Returns
    -------
    dict
        The metrics, with ``files`` (paths written) and ``analysis_wall_s``.
    """
    wall0 = time.perf_counter()
    bag_dir = _bag_dir(bag_path)
    if not os.path.exists(os.path.join(bag_dir, "metadata.yaml")):
        raise FileNotFoundError(f"no rosbag2 bag at {bag_path}")
    out_dir = out_dir or os.path.join(os.path.dirname(bag_dir), "analysis")
    bag = bagread.read_bag(bag_dir)  # BagError before anything is written
    os.makedirs(out_dir, exist_ok=True)
    bag["path"] = bag_dir
    timing = bagread.read_timing(bag_dir)
    summary = bagread.read_summary(bag_dir)
    m, ne = metrics_mod.compute_metrics(bag, timing, summary)
    timeline = fault_timeline(bag.get("events", []))
    if timeline is not None:
        m["faults"] = timeline
    cam = camera_nav(bag)
    if cam is not None:
        m["camera_nav"] = cam
    tel = bag["topics"].get("/atlas/gnc/telemetry")
    segments = metrics_mod.phase_segments(tel["t_ns"], tel["mode_name"]) if tel and "mode_name" in tel else []
    written = {}
    if plots:
        figures = dict(plots_mod.PLOTS, camera_nav=(camera_nav_plot, False)) if cam is not None else plots_mod.PLOTS
        for name, (fn, uses_ne) in figures.items():
            path = os.path.join(out_dir, f"{name}.png")
            arg = ne if uses_ne else bag
            kw = {} if name == "trajectory" else {"segments": segments}
            try:
                res = fn(arg, path, **kw)
            except Exception as exc:  # noqa: BLE001 - one bad plot must not lose the rest
                m.setdefault("plot_errors", {})[name] = f"{type(exc).__name__}: {exc}"
                res = None
            if res:
                written[name] = res
    m["plots"] = {k: os.path.basename(v) for k, v in written.items()}
    title = f"atlas run {m['summary'].get('scenario', '?')} (seed {m['summary'].get('seed', '?')})"
    if plots:
        with open(os.path.join(out_dir, "report.html"), "w") as fh:
            fh.write(report.render_report(m, written, title))
    m["analysis_wall_s"] = round(time.perf_counter() - wall0, 3)
    with open(os.path.join(out_dir, "metrics.json"), "w") as fh:
        json.dump(m, fh, indent=1, default=_json_default)
    m["files"] = (
        [os.path.join(out_dir, "metrics.json")]
        + list(written.values())
        + ([os.path.join(out_dir, "report.html")] if plots else [])
    )
    return m


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="./atlas analyze", description=__doc__.splitlines()[0])
    ap.add_argument("bag", help="bag directory (or the run directory holding bag/)")
    ap.add_argument("--out", help="output directory (default RUN_DIR/analysis)")
    ap.add_argument("--no-plots", action="store_true", help="metrics.json only")
    args = ap.parse_args(argv)
    from atlas_sim.run.rundir import describe_os_error

    try:
        m = analyze_bag(args.bag, args.out, plots=not args.no_plots)
    except (FileNotFoundError, bagread.BagError) as exc:
        print(f"atlas analyze: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the output directory: read-only, full, ...
        print(f"atlas analyze: cannot write the analysis: {describe_os_error(exc, args.out)}", file=sys.stderr)
        return 2
    out = os.path.dirname(m["files"][0])
    s = m["summary"]
    print(
        f"atlas analyze: {s.get('scenario')} {s.get('outcome')}; {len(m['plots'])} plots, "
        f"metrics.json and report.html in {out} ({m['analysis_wall_s']:.2f} s)"
    )
    for line in timeline_lines(m.get("faults")):  # the fault timeline, when the run had faults or FDIR
        print("  " + line)
    for line in camera_nav_lines(m.get("camera_nav")):  # image paths against the performance models
        print("  " + line)
    return 0


def bench(nominal_scenario_path: str, tmpdir: str) -> dict:
    """Time the analysis of a nominal bag (the run itself is not timed)."""
    from atlas_sim.modes.composed import run_composed
    from atlas_sim.run.scenario import load

    run_dir = os.path.join(tmpdir, "run")
    if not os.path.exists(os.path.join(run_dir, "bag", "metadata.yaml")):
        run_composed(load(nominal_scenario_path), run_dir)
    t0 = time.perf_counter()
    analyze_bag(os.path.join(run_dir, "bag"), os.path.join(tmpdir, "analysis"))
    wall = time.perf_counter() - t0
    t1 = time.perf_counter()
    bag = bagread.read_bag(os.path.join(run_dir, "bag"))
    read = time.perf_counter() - t1
    n = sum(len(v["t_ns"]) for v in bag["topics"].values())
    return {
        "analysis_wall_s": round(wall, 3),
        "bag_read_s": round(read, 3),
        "messages_decoded": n,
        "target_wall_s": 5.0,
    }


if __name__ == "__main__":
    raise SystemExit(main())
