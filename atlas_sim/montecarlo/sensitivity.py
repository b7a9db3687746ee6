"""Which dispersed parameters separate failing runs from successful ones.

Purpose
    For every dispersed scalar of a campaign, a ranked sensitivity of a requirement's
    outcome. The scalars are the sampled deviations (table columns ``dev:<path>``,
    atlas_sim.montecarlo.table): the rank statistics are the same as on the absolute
    values (the nominal is a constant shift), but the split threshold reads as a
    deviation from the nominal, and an attitude dispersion ranks on the rotation drawn
    (per body axis, and its angle) rather than on the composed rotation vector. A table
    without deviations (written before they were recorded) ranks on ``d:<path>``.

    - ``auc``: the probability that a failing run has a larger value than a successful
      one (Mann-Whitney U / (n_fail n_ok)); 0.5 means no separation; with its two-sided
      Mann-Whitney p-value;
    - ``rho_fail``: Spearman rank correlation between the value and the failure indicator;
    - ``split``: the best one-threshold classification stump (a depth-1 tree, Gini):
      threshold, side on which failures lie, and the failure fraction on each side;
    - ``rho_margin``: Spearman rank correlation with the requirement's margin (how far
      from the limit, positive passes) when the metric is a comparison; this ranks the
      parameters even when no run failed.

    Parameters are ranked by |auc - 0.5| when some runs failed, else by |rho_margin|. A
    categorical dispersion (a choice of names, e.g. which thruster fails) is ranked one
    value against the rest, as a 0/1 column per value (``with_indicators``).
Assumptions
    Independent runs; the rank statistics need no distributional assumption. With few
    failures the p-values say how much to trust the ranking.
References
    Mann, H. B. and Whitney, D. R. (1947); Breiman et al. (1984), CART (Gini impurity).
"""

from __future__ import annotations

import math
import re

import numpy as np


def with_indicators(df):
    """``df`` with a 0/1 column per value of each categorical dispersed column (a choice of
    strings, e.g. which thruster fails: ``dev:faults.0.unit=rcs.10``), so that a category is
    ranked like any numeric parameter (one value against the rest)."""
    prefix = "dev:" if any(str(c).startswith("dev:") for c in df.columns) else "d:"
    extra = {}
    for c in df.columns:
        if not str(c).startswith(prefix) or "=" in str(c):
            continue
        x = np.asarray(df[c], dtype=object)
        try:
            x.astype(float)
            continue  # numeric: ranked as it is
        except (TypeError, ValueError):
            pass
        values = sorted({str(v) for v in x})
        if 2 <= len(values) <= 100:
            for v in values:
                extra[f"{c}={v}"] = np.array([str(u) == v for u in x], dtype=float)
    if not extra:
        return df
    import pandas as pd

    return pd.concat([df, pd.DataFrame(extra, index=df.index)], axis=1)


def dispersed_columns(df) -> list[str]:
    """The numeric dispersed columns that vary across the runs: the deviations (``dev:``)
    when the table has them, else the absolute values (``d:``)."""
    prefix = "dev:" if any(str(c).startswith("dev:") for c in df.columns) else "d:"
    cols = []
    for c in df.columns:
        if not str(c).startswith(prefix):
            continue
        x = np.asarray(df[c], dtype=object)
        try:
            x = x.astype(float)
        except (TypeError, ValueError):
            continue
        x = x[np.isfinite(x)]
        if x.size >= 2 and np.ptp(x) > 0:
            cols.append(c)
    return cols


def best_split(x: np.ndarray, fail: np.ndarray) -> dict | None:
    """The threshold on x that best separates failures (Gini impurity decrease)."""
    order = np.argsort(x, kind="stable")
    xs, fs = x[order], fail[order].astype(float)
    n = xs.size
    if n < 2 or fs.sum() in (0, n):
        return None
    cum = np.cumsum(fs)
    tot = cum[-1]
    best = None
    for i in range(1, n):
        if xs[i] == xs[i - 1]:
            continue
        nl, nr = i, n - i
        pl, pr = cum[i - 1] / nl, (tot - cum[i - 1]) / nr
        gini = (nl * 2 * pl * (1 - pl) + nr * 2 * pr * (1 - pr)) / n
        if best is None or gini < best[0]:
            best = (gini, 0.5 * (xs[i] + xs[i - 1]), pl, pr)
    if best is None:
        return None
    p0 = tot / n
    gini, thr, pl, pr = best
    return {
        "threshold": float(thr),
        "failures_above": bool(pr > pl),
        "fail_fraction_below": float(pl),
        "fail_fraction_above": float(pr),
        "gini_decrease": float(2 * p0 * (1 - p0) - gini),
    }


def rank(df, passes: np.ndarray, margin: np.ndarray | None = None) -> list[dict]:
    """Ranked sensitivity of one requirement (``passes`` and ``margin`` aligned with df's rows)."""
    from scipy.stats import mannwhitneyu, spearmanr

    fail = ~np.asarray(passes, bool)
    nf = int(fail.sum())
    out = []
    df = with_indicators(df)
    for c in dispersed_columns(df):
        x = np.asarray(df[c], dtype=float)
        ok = np.isfinite(x)
        e = {"parameter": c.split(":", 1)[1], "column": c, "n": int(ok.sum()), "failures": int(fail[ok].sum())}
        if 0 < fail[ok].sum() < ok.sum():
            u = mannwhitneyu(x[ok & fail], x[ok & ~fail], alternative="two-sided")
            e["auc"] = float(u.statistic / (fail[ok].sum() * (~fail[ok]).sum()))
            e["p_value"] = float(u.pvalue)
            e["rho_fail"] = float(spearmanr(x[ok], fail[ok].astype(float)).statistic)
            e["split"] = best_split(x[ok], fail[ok])
        if margin is not None:
            m = np.asarray(margin, float)
            mm = ok & np.isfinite(m)
            if mm.sum() >= 3 and np.ptp(m[mm]) > 0:
                r = spearmanr(x[mm], m[mm])
                e["rho_margin"], e["p_margin"] = float(r.statistic), float(r.pvalue)
        score = abs(e["auc"] - 0.5) * 2 if "auc" in e else abs(e.get("rho_margin", 0.0) or 0.0)
        e["score"] = 0.0 if math.isnan(score) else float(score)
        out.append(e)
    out.sort(key=lambda e: -e["score"])
    return out if (nf or margin is not None) else []


_UNIT = re.compile(r"_(mps2|mps|dps|deg_ph|deg|rad|kg|kgm2|m|s|n|nm|hz)(?![A-Za-z0-9])", re.I)
_UNIT_NAMES = {
    "mps2": "m/s^2",
    "mps": "m/s",
    "dps": "deg/s",
    "deg_ph": "deg/h",
    "n": "N",
    "nm": "N m",
    "kgm2": "kg m^2",
    "hz": "Hz",
}


def unit_of(name: str) -> str:
    """The unit a parameter or metric name carries in its suffix (``dr_L_m[0]``: m), or "-"."""
    found = _UNIT.findall(name.split(".")[-1]) or _UNIT.findall(name)
    return _UNIT_NAMES.get(found[-1].lower(), found[-1]) if found else "-"


def plot(
    df, ranking: list[dict], passes: np.ndarray, margin: np.ndarray | None, title: str, path: str, metric: str = ""
) -> str:
    """Bar chart of the ranked sensitivity, and the top parameters against the margin to the
    limit of ``metric`` (or against pass/fail); axes in the units the names carry."""
    from atlas_sim.figures import subplots

    top = ranking[:10]
    k = min(3, len(top))
    df = with_indicators(df)
    fig, axes = subplots(1, 1 + k, figsize=(4.5 * (1 + k), 4.2), squeeze=False)
    ax = axes[0, 0]
    names = [e["parameter"].replace("modules.", "").replace(".params", "") for e in top][::-1]
    vals = [(e["auc"] - 0.5) * 2 if "auc" in e else e.get("rho_margin", 0.0) for e in top][::-1]
    ax.barh(range(len(vals)), vals, color=["C3" if v > 0 else "C0" for v in vals])
    ax.set_yticks(range(len(vals)))
    ax.set_yticklabels(names, fontsize=7)
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlabel("2 (AUC - 0.5) [-]" if top and "auc" in top[0] else "Spearman rho with the margin [-]")
    ax.set_title(title, fontsize=9)
    fail = ~np.asarray(passes, bool)
    for i, e in enumerate(top[:k]):
        a = axes[0, 1 + i]
        x = np.asarray(df[e.get("column", "d:" + e["parameter"])], float)
        if margin is not None and np.isfinite(np.asarray(margin, float)).any():
            y = np.asarray(margin, float)
            a.axhline(0, color="r", lw=0.8, ls="--")
            a.set_ylabel(f"margin to the limit, > 0 passes [{unit_of(metric)}]")
        else:
            y = fail.astype(float) + np.random.default_rng(0).uniform(-0.1, 0.1, fail.size)
            a.set_yticks([0, 1])
            a.set_yticklabels(["pass", "fail"])
            a.set_ylabel("outcome [-]")
        a.plot(x[~fail], y[~fail], "o", ms=3, label="pass")
        a.plot(x[fail], y[fail], "rx", ms=6, label="fail")
        if e.get("split"):
            a.axvline(e["split"]["threshold"], color="k", ls=":", lw=1, label="best split")
        col = e.get("column", "d:" + e["parameter"])
        a.set_xlabel(
            ("deviation of " if col.startswith("dev:") else "")
            + e["parameter"]
            + f" [{unit_of(col[col.index(':') + 1 :])}]",
            fontsize=7,
        )
        a.grid(True, alpha=0.3)
    if k:  # one legend for the scatter panels (pass, fail, the best split)
        seen = {}
        for a in axes[0, 1 : 1 + k]:
            for h, lab in zip(*a.get_legend_handles_labels()):
                seen.setdefault(lab, h)
        axes[0, 1].legend(list(seen.values()), list(seen), fontsize=7)
    fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path, dpi=80)
    return path
