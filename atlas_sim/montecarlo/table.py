"""The campaign table (one row a run) and the campaign summary.

Columns: run, seed, status (ok | error | lost), outcome, success, failure_reason, one
column per dispersed scalar (``d:<path>``, ``d:<path>[i]`` for vector components: the
absolute value the run used) and beside it what was sampled (``dev:<path>``,
``dev:<path>[i]``: the value minus the nominal; for an attitude dispersion
``dev:<path>.rotvec_deg[i]``, the small rotation drawn [deg, body axes], and
``dev:<path>.angle_deg``, its angle; for a choice the chosen value),
touchdown figures (td_*), propellant, navigation errors at the end (nav_*), filter
health (the run summary's ``filter_health``: ``nav_in3sigma_position``, ``_velocity``,
``_attitude``, the fraction of the run's navigation error samples inside the filter's
3 sigma on all three axes; per sensor ``accepted:<sensor>``, ``rejected:<sensor>`` and
``rejected_frac:<sensor>``, the measurement counts at the end of the run), t_end_s,
wall_s, digest, worker, bag (kept bag path or empty).

The campaign summary warns (``warnings``) about every run that landed while a sensor had
more than ``REJECTED_MOST`` of its updates rejected: the filter may have flown blind on it.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_sim.analysis.faults import table_columns as fault_columns
from atlas_sim.montecarlo.stats import clopper_pearson_interval, describe, ellipse_axes, wilson_interval, worst_tail

TD_KEYS = ("v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "miss_m")
REJECTED_MOST = 0.5  # a landed run whose sensor had more of its updates rejected is named
# The touchdown figures whose worst tail a campaign reports (key -> terminal label).
TAIL_KEYS = {
    "v_vertical_mps": "|v_vertical| [m/s]",
    "v_horizontal_mps": "|v_horizontal| [m/s]",
    "tilt_deg": "tilt [deg]",
    "miss_m": "miss [m]",
}


def _flat_values(values: dict, prefix: str = "d:") -> dict:
    """One column per scalar: ``<prefix><path>``, ``[i]`` for list components, ``.<key>``
    for mapping entries (an attitude deviation); anything else as text."""
    out = {}
    for path, v in values.items():
        name = f"{prefix}{path}"
        if isinstance(v, dict):
            out.update(_flat_values({f"{path}.{k}": x for k, x in v.items()}, prefix))
        elif isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            for i, x in enumerate(v):
                out[f"{name}[{i}]"] = float(x)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[name] = float(v)
        else:
            out[name] = str(v)
    return out


def table_row(row: dict) -> dict:
    """The flat table row of a run result (runner.run_task)."""
    s = row.get("summary") or {}
    td = s.get("touchdown") or {}
    ne = s.get("nav_error") or {}
    r = td.get("r_BL_L_m") or [math.nan] * 3
    out = {
        "run": int(row["run"]),
        "seed": int(row["seed"]),
        "status": row["status"],
        "outcome": s.get("outcome", row["status"]),
        "success": bool(row["success"]),
        "failure_reason": row.get("failure_reason", ""),
    }
    devs = row.get("deviations") or {}
    for path, v in (row.get("values") or {}).items():  # each deviation beside its value
        out.update(_flat_values({path: v}))
        if path in devs:
            out.update(_flat_values({path: devs[path]}, "dev:"))
    for k in TD_KEYS:
        v = td.get(k)
        out[f"td_{k}"] = float(v) if v is not None else math.nan
    out["td_x_m"], out["td_y_m"] = float(r[0]), float(r[1])
    tgt = td.get("target_L_m") or [math.nan, math.nan]
    out["td_target_x_m"], out["td_target_y_m"] = float(tgt[0]), float(tgt[1])
    out["td_within_criteria"] = bool(td.get("within_criteria", False))
    out["propellant_used_kg"] = float(s.get("propellant_used_kg", math.nan))
    out["propellant_remaining_kg"] = float(s.get("propellant_remaining_kg", math.nan))
    out["nav_position_m"] = float(ne.get("position_m", math.nan))
    out["nav_velocity_mps"] = float(ne.get("velocity_mps", math.nan))
    out["nav_attitude_deg"] = float(ne.get("attitude_deg", math.nan))
    out.update(_health_columns(s.get("filter_health")))
    out.update(fault_columns(s.get("faults")))
    out["diverts_done"] = int(s.get("diverts_done", 0) or 0)
    out["t_end_s"] = float(s.get("t_end_s", math.nan))
    out["wall_s"] = float(row.get("wall_s", math.nan))
    out["digest"] = s.get("digest", "")
    out["worker"] = row.get("worker", "")
    out["bag"] = row.get("bag") or ""
    return out


def _health_columns(health: dict | None) -> dict:
    """Table columns of a run summary's filter_health (atlas_sim.analysis.metrics.filter_health)."""
    ins = (health or {}).get("inside_3sigma") or {}
    out = {
        f"nav_in3sigma_{q}": math.nan if ins.get(q) is None else float(ins[q])
        for q in ("position", "velocity", "attitude")
    }
    for name, c in ((health or {}).get("sensors") or {}).items():
        out[f"accepted:{name}"], out[f"rejected:{name}"] = int(c["accepted"]), int(c["rejected"])
        out[f"rejected_frac:{name}"] = math.nan if c["rejected_frac"] is None else float(c["rejected_frac"])
    return out


def rejected_sensor_warnings(df, threshold: float = REJECTED_MOST) -> list[dict]:
    """Runs that landed while a sensor had more than ``threshold`` of its updates rejected:
    [{run, seed, sensor, rejected, updates, rejected_frac, text}], by run and sensor."""
    out = []
    if not len(df) or "outcome" not in df:
        return out
    landed = (df["outcome"] == "landed").to_numpy()
    for col in [c for c in df.columns if str(c).startswith("rejected_frac:")]:
        name = col.split(":", 1)[1]
        frac = df[col].to_numpy(float)
        for i in np.flatnonzero(landed & (np.nan_to_num(frac, nan=0.0) > threshold)):
            r = df.iloc[i]
            rej = int(r[f"rejected:{name}"])
            n = rej + int(r[f"accepted:{name}"])
            out.append(
                {
                    "run": int(r["run"]),
                    "seed": int(r["seed"]),
                    "sensor": name,
                    "rejected": rej,
                    "updates": n,
                    "rejected_frac": float(frac[i]),
                    "text": f"run {int(r['run'])} (seed {int(r['seed'])}) landed with {name} rejected at "
                    f"{rej} of its {n} updates ({100 * frac[i]:.0f} %)",
                }
            )
    out.sort(key=lambda w: (w["run"], w["sensor"]))
    return out


def write_table(rows: list[dict], path_stem: str):
    """Write ``path_stem``.parquet (and .csv); return the pandas DataFrame."""
    import pandas as pd

    df = pd.DataFrame([table_row(r) for r in rows]).sort_values("run").reset_index(drop=True)
    try:
        df.to_parquet(path_stem + ".parquet", index=False)
    except Exception:  # noqa: BLE001 - no pyarrow: the CSV is the table
        pass
    df.to_csv(path_stem + ".csv", index=False)
    return df


def touchdown_tail(df) -> dict:
    """{figure: {n, p95, p99, max} of its absolute value} over the runs of a campaign table
    that touched down (TAIL_KEYS); None for a figure no run has. ``mc`` and ``tune`` both
    report this."""
    return {k: (worst_tail(df[f"td_{k}"].to_numpy()) if f"td_{k}" in df else None) for k in TAIL_KEYS}


def format_tail(tail: dict | None) -> str:
    """``p95 / p99 / max`` of a worst_tail entry, 3 significant digits ('-' when absent)."""
    return "-" if not tail else f"{tail['p95']:.3g} / {tail['p99']:.3g} / {tail['max']:.3g}"


def campaign_summary(df, wall_s: float, workers: int) -> dict:
    """Success rate with 95 % intervals, outcome counts, the worst tail of the touchdown
    figures (``touchdown_tail``), percentiles of the key figures (signed, as in the table)."""
    n = int(len(df))
    k = int(df["success"].sum()) if n else 0
    out = {
        "runs": n,
        "successes": k,
        "success_rate": k / n if n else math.nan,
        "success_ci95_wilson": list(wilson_interval(k, n)),
        "success_ci95_clopper_pearson": list(clopper_pearson_interval(k, n)),
        "outcomes": {str(o): int(c) for o, c in df["outcome"].value_counts().items()} if n else {},
        "failures": [
            {"run": int(r.run), "seed": int(r.seed), "reason": r.failure_reason}
            for r in df.itertuples()
            if not r.success
        ],
        "wall_s": wall_s,
        "workers": workers,
        "wall_per_run_s": wall_s / n if n else math.nan,
        "run_wall_s": describe(df["wall_s"]) if n else None,
        "touchdown_tail": touchdown_tail(df) if n else {k: None for k in TAIL_KEYS},
        "percentiles": {},
    }
    cols = [f"td_{k}" for k in TD_KEYS] + [
        "td_x_m",
        "td_y_m",
        "propellant_used_kg",
        "propellant_remaining_kg",
        "nav_position_m",
        "nav_velocity_mps",
        "nav_attitude_deg",
    ]
    for c in cols:
        if c in df:
            out["percentiles"][c] = describe(df[c].to_numpy())
    if n:
        xy = df[["td_x_m", "td_y_m"]].to_numpy(float)
        out["landing_ellipse"] = ellipse_axes(xy)
    out["warnings"] = rejected_sensor_warnings(df)
    return out
