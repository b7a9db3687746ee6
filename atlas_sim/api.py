"""The atlas Python API: run scenarios and read their results as data, from a script or a notebook.

Purpose
    What the command line does, as functions that return objects::

        import atlas_sim.api as atlas

        run = atlas.run("scenarios/nominal.yaml", seed=7, set={"modules.gnc.params.x": 1.0})
        run.outcome, run.touchdown["miss_m"]          # the summary, as attributes
        truth = run.topic("/atlas/dke/truth")         # pandas DataFrame, index t_s (sim time)
        run.events                                    # DataFrame of the run's events (with their text)
        run.plot("velocities")                        # a matplotlib Figure
        metrics = run.analyze()                       # metrics.json, plots, report.html
        same = atlas.load(run.path)                   # the same Run, from disk
        table = atlas.mc("campaigns/nominal_mc.yaml", runs=20, workers=2)

    The CLI (``./atlas run``, ``./atlas analyze``, ``./atlas mc``) calls these functions.
Assumptions
    Column names are the message fields, whose names carry their frame and unit as in the
    .msg files (``r_bl_l_m``, ``altitude_m``); an array field of length k becomes k
    columns ``name[0]`` ... ``name[k-1]``. The index ``t_s`` is the header's sim time [s].
    Fields that are nested messages (other than the header) or string arrays are left out.
Limitations
    ``run()`` blocks until the run ends; it runs composed by default (the fastest way from a
    notebook), ``mode="distributed"`` starts the ROS 2 nodes as ``./atlas run`` does.
"""

from __future__ import annotations

import os
from typing import Any
from collections.abc import Mapping

import numpy as np

from atlas_sim.run.rundir import RunDirError, RunDirTaken, default_run_dir, new_run_dir

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class AtlasError(RuntimeError):
    """A run could not be started or a run directory could not be read; the message says why."""


def _resolve(path: str) -> str:
    """A scenario or campaign path as given, else relative to the project root."""
    if os.path.exists(path) or os.path.isabs(path):
        return path
    alt = os.path.join(ROOT, path)
    return alt if os.path.exists(alt) else path


def load_scenario(
    scenario: str, seed: int | None = None, set: Mapping[str, Any] | None = None, gnc_command: str | None = None
):
    """Load and validate a scenario with overrides (``set``: dotted scenario path -> value)."""
    from atlas_sim.run.scenario import load

    overrides = {"gnc": {"command": gnc_command}} if gnc_command else {}
    kwargs = {"seed": seed, "overrides": overrides}
    if set:
        kwargs["sets"] = dict(set)
    return load(_resolve(scenario), **kwargs)


def run(
    scenario: str = "scenarios/nominal.yaml",
    *,
    seed: int | None = None,
    mode: str = "composed",
    set: Mapping[str, Any] | None = None,
    out: str | None = None,
    gnc_command: str | None = None,
    progress: bool = False,
    live_port: int | None = None,
    realtime: float | None = None,
) -> Run:
    """Run a scenario and return its Run.

    Parameters
    ----------
    scenario : str
        Scenario file (relative paths also resolve against the project root).
    seed : int, optional
        Overrides the scenario's seed.
    mode : {"composed", "distributed"}
        composed: one process, no DDS; distributed: one ROS 2 node per module. With
        ``gnc_command``, composed means hybrid (built-in modules composed, the candidate
        as a ROS 2 node).
    set : mapping, optional
        Scenario overrides by dotted path, typed and validated by the schema and recorded in
        the bag's scenario, e.g. ``{"modules.gnc.params.control.kp": 0.5}``.
    out : str, optional
        Run directory (default ``runs/<scenario>-<time>-<pid>-<n>``, under ``$ATLAS_RUNS_DIR``
        when set); must not hold a run.
    live_port : int, optional
        Stream the run to Foxglove (WebSocket) on this port while it flies.
    realtime : float, optional
        Pace sim time at this multiple of wall-clock time (for watching live).
    """
    from atlas_core.config import ConfigError

    try:
        scen = load_scenario(scenario, seed, set, gnc_command)
    except ConfigError as exc:
        raise AtlasError(f"scenario refused: {exc}") from exc
    mode = run_mode(scen, mode)
    try:
        out = new_run_dir(out, scen.name, mode)
    except RunDirTaken as exc:
        raise AtlasError(f"{exc}; choose another out") from exc
    except RunDirError as exc:
        raise AtlasError(f"cannot run: {exc}") from exc
    execute(scen, out, mode, progress=progress, live_port=live_port, realtime=realtime)
    return Run(out)


def run_mode(scen, mode: str) -> str:
    """The mode a run of ``scen`` asked for in ``mode`` runs in: composed with a commanded module is hybrid."""
    if mode == "composed" and any(m.command for m in scen.modules):
        return "hybrid"  # a commanded module is never ignored
    return mode


def execute(
    scen, out: str, mode: str, progress: bool = False, live_port: int | None = None, realtime: float | None = None
) -> dict:
    """Fly a loaded scenario into ``out`` in ``mode``; the summary."""
    from atlas_sim.bag.live import live_options

    opts = live_options(live_port, realtime)
    mode = run_mode(scen, mode)
    if mode == "composed":
        from atlas_sim.modes.composed import run_composed

        return run_composed(scen, out, progress=progress, **opts)
    if mode == "hybrid":
        from atlas_sim.modes.hybrid import run_hybrid

        return run_hybrid(scen, out, progress=progress, **opts)
    if mode == "distributed":
        from atlas_sim.modes.distributed import run_distributed

        return run_distributed(scen, out, progress=progress, **opts)
    raise AtlasError(f"mode must be 'composed', 'hybrid' or 'distributed', got {mode!r}")


def load(path: str) -> Run:
    """The Run of a run directory, its bag directory or its .mcap file."""
    return Run(path)


def load_campaign(campaign, seed: int | None = None, set: Mapping[str, Any] | None = None):
    """A campaign file (or a plain scenario file: a campaign without dispersions), or a loaded
    Campaign, checked, with its seed and its scenario changed (``set``: dotted path -> value,
    over the campaign's own ``set:``); AtlasError ``campaign refused: ...`` if it cannot be run."""
    import dataclasses

    from atlas_core.config import ConfigError
    from atlas_sim.montecarlo import campaign as campaign_mod
    from atlas_sim.montecarlo.engine import with_sets
    from atlas_sim.run.scenario import check_seed

    try:
        camp = campaign_mod.load_campaign(_resolve(campaign)) if isinstance(campaign, str) else campaign
        if seed is not None:
            camp = dataclasses.replace(camp, seed=check_seed(seed, "--seed"))
        if set:
            camp = with_sets(camp, dict(set))
    except (ConfigError, ValueError) as exc:
        raise AtlasError(f"campaign refused: {exc}") from exc
    return camp


def mc(
    campaign,
    runs: int | None = None,
    workers: int = 2,
    out: str | None = None,
    scheduler: str | None = None,
    set: Mapping[str, Any] | None = None,
    *,
    seed: int | None = None,
    verify: bool = False,
    max_runs: int | None = None,
    max_wall: float | None = None,
    keep_bags=(),
    progress: bool = False,
    log=None,
):
    """Run (or resume) a Monte Carlo campaign; the campaign table (one row a run) as a DataFrame.

    Parameters
    ----------
    campaign : str or Campaign
        Campaign file (``campaigns/*.yaml``), plain scenario file, or a loaded campaign
        (``load_campaign``).
    runs : int, optional
        Number of runs (default: the campaign's ``runs``); with ``verify``, see ``max_runs``.
    workers : int
        Local Dask worker processes (0: the runs fly in this process).
    out : str, optional
        Campaign folder (default ``runs/mc-<name>-<time>-<pid>-<n>``); one that holds an
        interrupted run of the same campaign is resumed.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``), instead of local workers.
    set, seed : optional
        The campaign's scenario changed at dotted paths, and its seed (as ``load_campaign``).
    verify : bool
        Sequential verification of the campaign's requirements: the runs stop as soon as
        every requirement is decided; ``max_runs`` is the budget.
    max_runs : int, optional
        Run budget (with ``verify``: of the sequential test; else a cap on ``runs``).
    max_wall : float, optional
        Stop after this wall time [s] (the folder resumes).
    keep_bags : iterable of int
        Runs whose bags are kept, beside the campaign's ``keep_bags`` and every failed run.
    progress : bool
        The progress bar on stderr.
    log : file, optional
        Where to say what is run (the plan of a verification, the run count, the folder).

    Returns
    -------
    DataFrame
        campaign.parquet of ``out``; ``attrs["summary"]`` is its summary.json (with
        ``"verification"`` when verifying), ``attrs["out"]`` the folder, ``attrs["campaign"]``
        the campaign as run.

    Raises
    ------
    AtlasError
        The campaign is refused, the folder cannot be used or the scheduler cannot be reached;
        the message says why (nothing is run).
    """
    import pandas as pd

    from atlas_core.config import ConfigError
    from atlas_sim.montecarlo.engine import (
        CampaignError,
        Interrupt,
        check_limits,
        run_campaign,
    )
    from atlas_sim.montecarlo.runner import SchedulerError

    camp = load_campaign(campaign, seed, set)
    try:
        check_limits(camp, runs, max_runs, max_wall, verify, campaign if isinstance(campaign, str) else None)
    except ConfigError as exc:
        raise AtlasError(f"campaign refused: {exc}") from exc
    out = out or default_run_dir("mc-" + camp.name)
    made = not os.path.exists(out)  # removed again if the scheduler cannot be reached
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise AtlasError(f"cannot use {out}: {exc.strerror}") from exc
    if verify:
        from atlas_sim.montecarlo.verification import default_budget, describe_plan

        n = max_runs or camp.max_runs or default_budget(camp.requirements)
        if log is not None:
            print(describe_plan(camp.requirements, n), file=log)
    else:
        n = runs or camp.runs
        if max_runs:
            n = min(n, max_runs)
    if log is not None:
        where = f"scheduler {scheduler}" if scheduler else f"{workers} workers"
        print(f"atlas mc: {camp.name}, {'at most ' if verify else ''}{n} runs, {where} -> {out}", file=log)
    try:
        with Interrupt() as intr:
            summ = run_campaign(
                camp,
                n,
                out,
                workers=workers,
                scheduler=scheduler,
                progress=progress,
                keep={int(k) for k in keep_bags},
                max_wall_s=max_wall,
                verify=verify,
                interrupt=intr,
            )
    except CampaignError as exc:
        raise AtlasError(str(exc)) from exc
    except SchedulerError as exc:
        if made:
            try:
                os.rmdir(out)  # empty: nothing is written before the client connects
            except OSError:
                pass
        raise AtlasError(str(exc)) from exc
    except OSError as exc:
        raise AtlasError(f"{exc.filename or out}: {exc.strerror}") from exc
    table = pd.read_parquet(os.path.join(out, "campaign.parquet"))
    table.attrs.update({"summary": summ, "out": out, "campaign": camp})
    return table


def mc_rerun(campaign, run: int, out: str, seed: int | None = None, set: Mapping[str, Any] | None = None) -> dict:
    """Run ``run`` of a campaign again, in this process, into ``out``/rerun_KKKKK, and compare its
    digest with the campaign table in ``out`` (``matches``: True, False, or None without a table)."""
    from atlas_sim.montecarlo.engine import rerun

    camp = load_campaign(campaign, seed, set)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise AtlasError(f"cannot use {out}: {exc.strerror}") from exc
    return rerun(camp, run, out)


class Run:
    """One run on disk: its summary, topics as DataFrames, events, plots and analysis."""

    def __init__(self, path: str):
        path = os.path.abspath(path)
        if path.endswith(".mcap"):
            path = os.path.dirname(path)
        if os.path.exists(os.path.join(path, "bag", "metadata.yaml")):
            self.path, self.bag_dir = path, os.path.join(path, "bag")
        elif os.path.exists(os.path.join(path, "metadata.yaml")):
            self.path, self.bag_dir = os.path.dirname(path), path
        else:
            raise AtlasError(f"no atlas run at {path} (no bag/metadata.yaml)")
        self._frames: dict[str, Any] = {}
        self._summary = None

    # ---------------------------------------------------------------- summary
    @property
    def summary(self) -> dict:
        """summary.json of the run ({} when the run left none)."""
        if self._summary is None:
            from atlas_sim.analysis.bagread import read_summary

            self._summary = read_summary(self.bag_dir) or {}
        return self._summary

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        s = self.summary
        if name in s:
            return s[name]
        raise AttributeError(f"Run has no attribute {name!r} (summary keys: {', '.join(sorted(s))})")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.summary))

    def __repr__(self) -> str:
        s = self.summary
        return f"Run({self.path!r}: {s.get('scenario', '?')}, seed {s.get('seed', '?')}, {s.get('outcome', '?')})"

    @property
    def metadata(self) -> dict:
        """The bag's custom metadata (atlas.scenario_yaml, atlas.seed, atlas.mode, ...)."""
        from atlas_sim.analysis.bagread import bag_metadata

        return bag_metadata(self.bag_dir)

    # ---------------------------------------------------------------- topics
    @property
    def topics(self) -> dict[str, str]:
        """topic -> message type of every topic in the bag."""
        from atlas_sim.analysis.bagread import topic_types

        return topic_types(self.bag_dir)

    def topic(self, name: str):
        """One topic as a DataFrame: index ``t_s``, a column per field (array fields: ``f[i]``)."""
        if name not in self._frames:
            self._read([name])
        return self._frames[name]

    def read_all(self) -> dict:
        """Every topic of the bag as DataFrames (decoded in one pass)."""
        self._read([t for t in self.topics if t not in self._frames])
        return dict(self._frames)

    def _read(self, names: list[str]) -> None:
        from atlas_sim.analysis.bagread import ARRAY_LABELS, EVENTS_TOPIC, read_columns

        types = self.topics
        unknown = [n for n in names if n not in types]
        if unknown:
            raise KeyError(f"{unknown[0]}: not in this bag (topics: {', '.join(sorted(types))})")
        cols = read_columns(self.bag_dir, [n for n in names if n != EVENTS_TOPIC])
        for n in names:
            if n == EVENTS_TOPIC:
                self._frames[n] = self.events
            else:
                self._frames[n] = _frame(cols.get(n, {"t_ns": np.zeros(0, np.int64)}), ARRAY_LABELS.get(types[n]))

    @property
    def events(self):
        """The run's events (/atlas/events): t_s, source, kind, text (the event in words,
        atlas_sim.events), detail (dict)."""
        import pandas as pd

        if "/atlas/events" not in self._frames:
            from atlas_sim.analysis.bagread import read_events
            from atlas_sim.events import describe

            ev = [{**e, "text": describe(e["kind"], e["detail"])} for e in read_events(self.bag_dir)]
            df = pd.DataFrame(ev, columns=["t_s", "source", "kind", "text", "detail"])
            self._frames["/atlas/events"] = df.set_index("t_s")
        return self._frames["/atlas/events"]

    # ---------------------------------------------------------------- figures
    def plot(self, kind: str = "velocities", fig=None):
        """A standard figure (atlas_sim.analysis.plots.PLOTS: trajectory, velocities, attitude,
        actuators, nav_error, slosh, mass) as a matplotlib Figure.

        The Figure is built without pyplot (a notebook shows it as a cell's value; save it
        with ``savefig``); ``fig`` draws into a given Figure instead, e.g. ``plt.figure()``
        for a window that ``plt.show()`` opens."""
        from atlas_sim.analysis import bagread
        from atlas_sim.analysis import metrics as metrics_mod
        from atlas_sim.analysis import plots as plots_mod

        if kind not in plots_mod.PLOTS:
            raise ValueError(f"unknown plot {kind!r}; one of {', '.join(plots_mod.PLOTS)}")
        if getattr(self, "_bag", None) is None:
            self._bag = bagread.read_bag(self.bag_dir)
        fn, uses_ne = plots_mod.PLOTS[kind]
        tel = self._bag["topics"].get("/atlas/gnc/telemetry")
        segments = metrics_mod.phase_segments(tel["t_ns"], tel["mode_name"]) if tel and "mode_name" in tel else []
        arg = metrics_mod.nav_errors(self._bag["topics"].get("/atlas/dke/truth"), tel) if uses_ne else self._bag
        if arg is None:
            raise AtlasError(f"this run holds no data for the {kind} plot")
        fig = fn(arg, None, segments=segments, fig=fig)
        if fig is None:
            raise AtlasError(f"this run holds no data for the {kind} plot")
        return fig

    def analyze(self, out: str | None = None, plots: bool = True) -> dict:
        """./atlas analyze: metrics (returned), metrics.json, plots and report.html in ``out``."""
        from atlas_sim.analysis.cli import analyze_bag

        return analyze_bag(self.bag_dir, out, plots=plots)


def _element_names(cols: dict, labels: tuple | None) -> dict[str, list[str]]:
    """field -> the names of its elements (``rejected`` -> ``["imu", "star_tracker", ...]``).

    ``labels`` is ``(names_field, fields)`` (analysis.bagread.ARRAY_LABELS). The names are
    used when they are the same in every message, distinct, and as many as each field's
    elements; otherwise ({}) the elements keep their index and the names stay a column.
    """
    if not labels or labels[0] not in cols:
        return {}
    names_field, fields = labels
    names = cols[names_field]
    first = tuple(names[0]) if len(names) else ()
    if not first or len(set(first)) != len(first) or any(tuple(x) != first for x in names):
        return {}
    fields = [f for f in fields if f in cols]
    if any(np.ndim(cols[f]) != 2 or np.shape(cols[f])[1] != len(first) for f in fields):
        return {}
    return {f: list(first) for f in fields}


def _frame(cols: dict, labels: tuple | None = None):
    """Column arrays of one topic -> DataFrame indexed by sim time [s].

    An array field gives a column per element, ``f[i]``, or ``f[name]`` when ``labels``
    names its elements (see ``_element_names``).
    """
    import pandas as pd

    t_ns = np.asarray(cols.get("t_ns", np.zeros(0, np.int64)))
    named = _element_names(cols, labels)
    skip = {"t_ns", labels[0]} if named else {"t_ns"}  # the names are in the column names
    data = {}
    for k, v in cols.items():
        if k in skip:
            continue
        v = np.asarray(v)
        if v.ndim == 2:
            for i, label in enumerate(named.get(k) or range(v.shape[1])):
                data[f"{k}[{label}]"] = v[:, i]
        else:
            data[k] = v
    df = pd.DataFrame(data, index=pd.Index(t_ns / 1e9, name="t_s"))
    return df
