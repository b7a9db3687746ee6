"""A Monte Carlo campaign end to end, as functions: its folder, journal and resumption, its runs
on Dask (atlas_sim.montecarlo.runner), its table, summary, plots and verification.

Purpose
    ``run_campaign(camp, n_runs, out_dir, ...)`` runs (or resumes) a campaign in a folder and
    returns its summary; ``rerun(camp, k, out_dir)`` runs one run again in this process and
    checks its digest against the campaign table. ``atlas_sim.api.mc`` (and through it
    ``./atlas mc``) and ``atlas_sim.linear.tune`` call them.

Assumptions
    The campaign folder is written by this process only; the workers send every result
    back through Dask (atlas_sim.montecarlo.runner).
"""

from __future__ import annotations

import json
import math
import os
import signal
import time

from atlas_core.config import ConfigError


class CampaignError(Exception):
    """A campaign folder that cannot be used (another campaign's, unreadable)."""


def make_spec(camp, k: int, keep: set[int], verify: bool = False) -> dict:
    """The task spec of run k (scenario mapping, seed, dispersed values, bag retention:
    named runs, failed runs and, when verifying, runs that fail a requirement)."""
    from atlas_sim.montecarlo.campaign import run_draws

    raw, seed, values, deviations = run_draws(camp, k)
    return {
        "run": k,
        "seed": seed,
        "values": values,
        "deviations": deviations,
        "scenario_raw": raw,
        "scenario_path": camp.scenario_path,
        "keep_bag": k in keep,
        "keep_if_fails": tuple(r.metric for r in camp.requirements) if verify else (),
    }


def not_run_row(camp, k: int) -> dict:
    from atlas_sim.montecarlo.campaign import run_seed

    return {
        "run": k,
        "seed": run_seed(camp.seed, k),
        "values": {},
        "status": "not run",
        "summary": None,
        "success": False,
        "failure_reason": "not run",
        "bag": None,
        "worker": "",
        "wall_s": math.nan,
        "timing": {},
    }


def with_sets(camp, sets: dict):
    """``camp`` with its scenario changed at dotted paths (``--set``; they win over the
    campaign's own ``set:`` entries), checked like the campaign file (ConfigError)."""
    import dataclasses

    from atlas_sim.montecarlo.campaign import check_paths
    from atlas_sim.run.scenario import apply_sets

    camp = dataclasses.replace(
        camp,
        scenario_raw=apply_sets(camp.scenario_raw, sets),
        fixed={k: v for k, v in camp.fixed.items() if k not in sets},
    )
    check_paths(camp)
    return camp


def check_limits(
    camp, runs: int | None, max_runs: int | None, max_wall_s: float | None, verify: bool, source: str | None = None
) -> None:
    """ConfigError unless the run count, the run budget and the wall-time bound are positive
    and a verification has requirements to verify (``source``: the campaign as the user named it)."""
    for name, v in (("--runs", runs), ("--max-runs", max_runs)):
        if v is not None and v < 1:
            raise ConfigError(f"{name}: expected a positive number of runs, got {v}")
    if max_wall_s is not None and not (max_wall_s > 0 and math.isfinite(max_wall_s)):
        raise ConfigError(f"--max-wall: expected a positive number of seconds, got {max_wall_s}")
    if verify and not camp.requirements:
        raise ConfigError(f"{source or camp.path}: --verify needs a requirements: list in the campaign file")


# ------------------------------------------------------------------ the campaign folder
def read_journal(out_dir: str) -> dict[int, dict]:
    """Finished runs recorded in out_dir/summaries.jsonl (a torn last line is ignored)."""
    rows = {}
    path = os.path.join(out_dir, "summaries.jsonl")
    if not os.path.exists(path):
        return rows
    with open(path) as fh:
        for line in fh:
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if isinstance(r, dict) and "run" in r and r.get("status") in ("ok", "error", "lost"):
                rows[int(r["run"])] = r
    return rows


def _check_folder(camp, out_dir: str) -> dict | None:
    """The campaign.json of out_dir (None: a new folder); CampaignError if it is another campaign's."""
    path = os.path.join(out_dir, "campaign.json")
    if not os.path.exists(path):
        if os.path.exists(os.path.join(out_dir, "summaries.jsonl")):
            raise CampaignError(f"{out_dir} holds runs but no campaign.json; choose another --out")
        return None
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (OSError, ValueError) as exc:
        raise CampaignError(f"{path}: unreadable ({exc}); choose another --out") from None
    if doc.get("fingerprint") != camp.fingerprint():
        raise CampaignError(
            f"{out_dir} holds another campaign ({doc.get('name')!r}, fingerprint "
            f"{doc.get('fingerprint')} != {camp.fingerprint()}: scenario, seed, set or "
            f"dispersions differ); choose another --out"
        )
    return doc


def _write_json(path: str, doc) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=1, default=_json_default)
    os.replace(tmp, path)


def _json_default(o):
    """numpy arrays and scalars as lists and numbers; anything else as text."""
    return o.tolist() if hasattr(o, "tolist") else str(o)


class Interrupt:
    """SIGINT/SIGTERM handler that records the signal instead of raising: the campaign
    loop sees it within a poll and stops cleanly."""

    def __init__(self):
        self.reason: str | None = None
        self._old = {}

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def _handle(self, signum, _frame):
        self.reason = f"interrupted ({signal.Signals(signum).name})"

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


# ------------------------------------------------------------------ one campaign
def run_campaign(
    camp,
    n_runs: int,
    out_dir: str,
    workers: int = 2,
    scheduler: str | None = None,
    progress: bool = True,
    keep: set[int] | None = None,
    task=None,
    max_wall_s: float | None = None,
    verify: bool = False,
    interrupt: Interrupt | None = None,
    client=None,
) -> dict:
    """Run (or resume) the campaign ``camp`` in ``out_dir``; return its summary.

    Plain campaigns run runs 0..n_runs-1. With ``verify``, ``n_runs`` is the budget and
    the runs stop as soon as every requirement of the campaign is decided
    (summary["verification"]). ``max_wall_s`` bounds the wall time; ``interrupt`` (an
    entered Interrupt) is polled for Ctrl-C/SIGTERM. Runs that did not finish are
    "not run" rows of the table; a later call with the same ``out_dir`` resumes.
    ``client``: a Dask client to run on (kept open), instead of a cluster started and
    closed for this campaign (a sweep of campaigns pays the cluster start once).
    """
    from atlas_sim.montecarlo import runner, table
    from atlas_sim.montecarlo.verification import Verifier

    wall0 = time.perf_counter()
    prev = _check_folder(camp, out_dir)
    own, cluster = client is None, None
    t_cluster = time.perf_counter()
    if own and (workers > 0 or scheduler):  # the cluster first: a scheduler out of reach leaves no folder made
        client, cluster = runner.start_client(workers, scheduler)
    t_cluster = time.perf_counter() - t_cluster
    try:
        os.makedirs(os.path.join(out_dir, "runs"), exist_ok=True)
    except OSError:
        if own:
            runner.close_quietly(client, cluster)
        raise
    keep = set(camp.keep_bags) | set(keep or ())
    done = {k: r for k, r in read_journal(out_dir).items() if k < n_runs}
    history = list((prev or {}).get("invocations", []))
    history.append(
        {
            "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "runs": n_runs,
            "verify": verify,
            "resumed_with": len(done),
            "workers": workers if not scheduler else None,
            "scheduler": scheduler or "local",
        }
    )
    _write_json(
        os.path.join(out_dir, "campaign.json"),
        {
            "name": camp.name,
            "campaign_file": camp.path,
            "scenario": camp.scenario_path,
            "fingerprint": camp.fingerprint(),
            "campaign_seed": camp.seed,
            "runs": n_runs,
            "keep_bags": sorted(keep),
            "dispersions": camp.dispersions,
            "set": camp.fixed,
            "requirements": [r.describe() for r in camp.requirements],
            "invocations": history,
            "seeds": "run k's seed: atlas_sim.montecarlo.campaign.run_seed(campaign_seed, k); every row of the table has it",
        },
    )
    verifier = Verifier(camp.requirements, n_runs) if verify else None
    if verifier:
        verifier.catch_up(done)
    todo = [k for k in range(n_runs) if k not in done]
    bar = runner.ProgressBar(n_runs, enabled=progress, done=len(done))
    journal = open(os.path.join(out_dir, "summaries.jsonl"), "a")
    inv0 = time.perf_counter()
    phases = {"setup_s": inv0 - wall0 - t_cluster}

    def on_row(row: dict) -> None:
        row = runner.store_run(row, out_dir)
        journal.write(json.dumps(row, default=_json_default) + "\n")
        journal.flush()
        done[row["run"]] = row
        bar.update(not row["success"])
        if verifier:
            verifier.catch_up(done)

    def should_stop() -> str | None:
        if interrupt is not None and interrupt.reason:
            return interrupt.reason
        if verifier and verifier.all_decided:
            return "verdict"
        if max_wall_s is not None and time.perf_counter() - wall0 > max_wall_s:
            return f"--max-wall {max_wall_s:g} s reached"
        return None

    specs = (make_spec(camp, k, keep, verify) for k in todo)
    reason, unfinished = None, []
    try:
        if client is None:
            reason, unfinished = runner.run_inline(specs, on_row, should_stop, **({"task": task} if task else {}))
        else:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})) or workers)
            phases["cluster_start_s"] = t_cluster + time.perf_counter() - inv0
            drv = runner.Driver(client, window=2 * n_workers + 2, **({"task": task} if task else {}))
            reason, unfinished = drv.run(specs, on_row, should_stop)
    finally:
        bar.finish()
        journal.close()
        if own and client is not None:
            runner.close_quietly(client, cluster)
    if interrupt is not None and interrupt.reason and not reason:
        reason = interrupt.reason
    phases["runs_s"] = time.perf_counter() - inv0 + t_cluster - phases.get("cluster_start_s", 0.0)
    invocation_wall = time.perf_counter() - inv0 + t_cluster
    wall = time.perf_counter() - wall0
    finished = [done[k] for k in sorted(done)]
    if verifier:  # the table lists the runs that finished, and those cut short by an interrupt
        missing = unfinished if reason and reason != "verdict" else []
    else:
        missing = [k for k in range(n_runs) if k not in done]
    rows = finished + [not_run_row(camp, k) for k in missing]
    df = table.write_table(rows, os.path.join(out_dir, "campaign"))
    df_done = df[df["status"] != "not run"].reset_index(drop=True)
    summ = table.campaign_summary(df_done, wall, workers if not scheduler else -1)
    ran = len(finished) - history[-1]["resumed_with"]
    if history[-1]["resumed_with"] and ran:
        summ["wall_per_run_s"] = invocation_wall / ran
    summ.update(
        {
            "campaign": camp.name,
            "scenario": camp.scenario_path,
            "campaign_seed": camp.seed,
            "scheduler": scheduler or "local",
            "planned_runs": n_runs,
            "not_run": len(missing),
            "stopped": reason,
            "resumed_with": history[-1]["resumed_with"],
            "runs_this_invocation": ran,
            "invocation_wall_s": invocation_wall,
        }
    )
    summ["plots"] = _plots(df_done, out_dir, summ)
    if verifier:
        from atlas_sim.montecarlo.verification import write_report

        summ["verification"] = write_report(
            verifier, camp, df_done, finished, out_dir, interrupted=bool(reason and reason.startswith("interrupted"))
        )
    phases["outputs_s"] = time.perf_counter() - wall0 - invocation_wall - phases["setup_s"]
    summ["phases_s"] = phases
    _write_json(os.path.join(out_dir, "summary.json"), summ)
    return summ


def _plots(df, out_dir: str, summ: dict) -> dict:
    from atlas_sim.montecarlo import plots

    out = {}
    for name, fn in plots.PLOTS.items():
        try:
            out[name] = os.path.basename(fn(df, os.path.join(out_dir, f"{name}.png")))
        except Exception as exc:  # noqa: BLE001 - one bad plot must not lose the rest
            summ.setdefault("plot_errors", {})[name] = f"{type(exc).__name__}: {exc}"
    return out


def rerun(camp, k: int, out_dir: str) -> dict:
    """Run k of the campaign again, in this process, into out_dir/rerun_K; compare its
    digest with out_dir's table."""
    from atlas_sim.montecarlo import runner

    spec = make_spec(camp, k, {k})
    row = runner.store_run(runner.run_task(spec), out_dir, run_dir=os.path.join(out_dir, f"rerun_{k:05d}"))
    digest = (row["summary"] or {}).get("digest", "")
    res = {
        "run": k,
        "seed": spec["seed"],
        "digest": digest,
        "outcome": (row["summary"] or {}).get("outcome"),
        "failure_reason": row["failure_reason"],
        "run_dir": os.path.join(out_dir, f"rerun_{k:05d}"),
        "bag": row["bag"],
        "campaign_digest": None,
    }
    csv = os.path.join(out_dir, "campaign.csv")
    if os.path.exists(csv):
        import pandas as pd

        df = pd.read_csv(csv, keep_default_na=False)
        hit = df[df["run"] == k]
        if len(hit):
            res["campaign_digest"] = str(hit.iloc[0]["digest"])
            res["campaign_seed_in_table"] = int(hit.iloc[0]["seed"])
    res["matches"] = None if not res["campaign_digest"] else res["campaign_digest"] == digest
    return res
