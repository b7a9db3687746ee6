"""The campaign table (one row a run) and the campaign summary.

Columns: run, seed, status (ok | error | lost), outcome, success, failure_reason, one
column per dispersed scalar (``d:<path>``, ``d:<path>[i]`` for vector components),
touchdown figures (td_*), propellant, navigation errors at the end (nav_*), t_end_s,
wall_s, digest, worker, bag (kept bag path or empty).
"""
from __future__ import annotations

import math

import numpy as np

from atlas_sim.montecarlo.stats import clopper_pearson_interval, describe, ellipse_axes, wilson_interval, worst_tail

TD_KEYS = ("v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "miss_m")
# The touchdown figures whose worst tail a campaign reports (key -> terminal label).
TAIL_KEYS = {"v_vertical_mps": "|v_vertical| [m/s]", "v_horizontal_mps": "|v_horizontal| [m/s]",
             "tilt_deg": "tilt [deg]", "miss_m": "miss [m]"}


def _flat_values(values: dict) -> dict:
    out = {}
    for path, v in values.items():
        if isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            for i, x in enumerate(v):
                out[f"d:{path}[{i}]"] = float(x)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            out[f"d:{path}"] = float(v)
        else:
            out[f"d:{path}"] = str(v)
    return out


def table_row(row: dict) -> dict:
    """The flat table row of a run result (runner.run_task)."""
    s = row.get("summary") or {}
    td = s.get("touchdown") or {}
    ne = s.get("nav_error") or {}
    r = td.get("r_BL_L_m") or [math.nan] * 3
    out = {"run": int(row["run"]), "seed": int(row["seed"]), "status": row["status"],
           "outcome": s.get("outcome", row["status"]), "success": bool(row["success"]),
           "failure_reason": row.get("failure_reason", "")}
    out.update(_flat_values(row.get("values", {})))
    for k in TD_KEYS:
        v = td.get(k)
        out[f"td_{k}"] = float(v) if v is not None else math.nan
    out["td_x_m"], out["td_y_m"] = float(r[0]), float(r[1])
    out["td_within_criteria"] = bool(td.get("within_criteria", False))
    out["propellant_used_kg"] = float(s.get("propellant_used_kg", math.nan))
    out["propellant_remaining_kg"] = float(s.get("propellant_remaining_kg", math.nan))
    out["nav_position_m"] = float(ne.get("position_m", math.nan))
    out["nav_velocity_mps"] = float(ne.get("velocity_mps", math.nan))
    out["nav_attitude_deg"] = float(ne.get("attitude_deg", math.nan))
    out["diverts_done"] = int(s.get("diverts_done", 0) or 0)
    out["t_end_s"] = float(s.get("t_end_s", math.nan))
    out["wall_s"] = float(row.get("wall_s", math.nan))
    out["digest"] = s.get("digest", "")
    out["worker"] = row.get("worker", "")
    out["bag"] = row.get("bag") or ""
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
    out = {"runs": n, "successes": k, "success_rate": k / n if n else math.nan,
           "success_ci95_wilson": list(wilson_interval(k, n)),
           "success_ci95_clopper_pearson": list(clopper_pearson_interval(k, n)),
           "outcomes": {str(o): int(c) for o, c in df["outcome"].value_counts().items()} if n else {},
           "failures": [{"run": int(r.run), "seed": int(r.seed), "reason": r.failure_reason}
                        for r in df.itertuples() if not r.success],
           "wall_s": wall_s, "workers": workers, "wall_per_run_s": wall_s / n if n else math.nan,
           "run_wall_s": describe(df["wall_s"]) if n else None,
           "touchdown_tail": touchdown_tail(df) if n else {k: None for k in TAIL_KEYS}, "percentiles": {}}
    cols = [f"td_{k}" for k in TD_KEYS] + ["td_x_m", "td_y_m", "propellant_used_kg", "propellant_remaining_kg",
                                          "nav_position_m", "nav_velocity_mps", "nav_attitude_deg"]
    for c in cols:
        if c in df:
            out["percentiles"][c] = describe(df[c].to_numpy())
    if n:
        xy = df[["td_x_m", "td_y_m"]].to_numpy(float)
        out["landing_ellipse"] = ellipse_axes(xy)
    return out
