"""Campaign plots (matplotlib Figures, atlas_sim.figures): landing dispersion in the site frame
with 1/2/3-sigma ellipses and the targets, touchdown velocity scatter against the limits,
propellant histogram. Every title gives the run count and the failures; units are scaled to
the data (atlas_sim.analysis.plots.scale); each function writes ``path`` and returns it, or
returns the Figure when ``path`` is None."""

from __future__ import annotations

import numpy as np

from atlas_sim.analysis.plots import scale
from atlas_sim.figures import subplots
from atlas_sim.montecarlo.stats import sigma_ellipse
from atlas_sim.run.summary import CRITERIA


def _save(fig, path):
    fig.tight_layout()
    if path is None:
        return fig
    fig.savefig(path, dpi=80)
    return path


def _count(df, shown: int | None = None) -> str:
    """'N runs, F failed' (and how many of them the plot can show)."""
    n = len(df)
    failed = int((~df["success"].to_numpy(bool)).sum()) if n and "success" in df else 0
    text = f"{n} runs, {failed} failed"
    return text if shown is None or shown == n else f"{text}; {shown} shown"


def landing_dispersion(df, path: str | None) -> str:
    """Touchdown points in the site frame L (east, north), 1/2/3-sigma ellipses, the targets."""
    fig, ax = subplots(figsize=(6, 6))
    xy = df[["td_x_m", "td_y_m"]].to_numpy(float)
    ok = np.all(np.isfinite(xy), axis=1)
    succ = df["success"].to_numpy(bool)
    k, unit = scale(xy[ok], "m") if ok.any() else (1.0, "m")
    xy = xy / k
    if (ok & succ).any():
        ax.plot(xy[ok & succ, 0], xy[ok & succ, 1], "o", ms=4, label="touchdown, success")
    if (ok & ~succ).any():
        ax.plot(xy[ok & ~succ, 0], xy[ok & ~succ, 1], "rx", ms=6, label="touchdown, failure")
    if ok.sum() >= 3:
        for n, ls in ((1, "-"), (2, "--"), (3, ":")):
            e = sigma_ellipse(xy[ok], n)
            ax.plot(e[:, 0], e[:, 1], "k", ls=ls, lw=1, label=f"{n}-sigma ellipse")
    ax.plot([0], [0], "k^", ms=8, label="landing site")
    if {"td_target_x_m", "td_target_y_m"} <= set(df.columns):
        tg = df[["td_target_x_m", "td_target_y_m"]].to_numpy(float) / k
        tg = np.unique(tg[np.all(np.isfinite(tg), axis=1)].round(6), axis=0)
        far = tg[np.hypot(tg[:, 0], tg[:, 1]) > 1e-9]  # targets other than the site (diverts)
        if len(far):
            ax.plot(far[:, 0], far[:, 1], "gs", mfc="none", ms=8, label="divert target")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"east of the site [{unit}]")
    ax.set_ylabel(f"north of the site [{unit}]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Landing dispersion ({_count(df, int(ok.sum()))})")
    return _save(fig, path)


def touchdown_velocity(df, path: str | None) -> str:
    """|v_vertical| against v_horizontal at touchdown, with the criteria limits."""
    fig, ax = subplots(figsize=(6, 5))
    vh = df["td_v_horizontal_mps"].to_numpy(float)
    vv = np.abs(df["td_v_vertical_mps"].to_numpy(float))
    succ = df["success"].to_numpy(bool)
    ok = np.isfinite(vh) & np.isfinite(vv)
    if (ok & succ).any():
        ax.plot(vh[ok & succ], vv[ok & succ], "o", ms=4, label="success")
    if (ok & ~succ).any():
        ax.plot(vh[ok & ~succ], vv[ok & ~succ], "rx", ms=6, label="failure")
    ax.axvline(
        CRITERIA["v_horizontal_mps"],
        color="r",
        ls="--",
        lw=1,
        label=f"horizontal limit {CRITERIA['v_horizontal_mps']:g} m/s",
    )
    ax.axhline(
        CRITERIA["v_vertical_mps"], color="m", ls="-.", lw=1, label=f"vertical limit {CRITERIA['v_vertical_mps']:g} m/s"
    )
    ax.set_xlim(0.0, max(CRITERIA["v_horizontal_mps"], float(np.nanmax(vh[ok])) if ok.any() else 0.0) * 1.15)
    ax.set_ylim(0.0, max(CRITERIA["v_vertical_mps"], float(np.nanmax(vv[ok])) if ok.any() else 0.0) * 1.15)
    ax.set_xlabel("horizontal velocity at touchdown [m/s]")
    ax.set_ylabel("|vertical velocity| at touchdown [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Touchdown velocity ({_count(df, int(ok.sum()))})")
    return _save(fig, path)


def propellant_histogram(df, path: str | None) -> str:
    """Histogram of the propellant used [kg], with its p99."""
    fig, ax = subplots(figsize=(6, 4))
    p = df["propellant_used_kg"].to_numpy(float)
    p = p[np.isfinite(p)]
    if p.size:
        ax.hist(p, bins=max(5, min(40, int(np.sqrt(p.size)) * 2)), color="C0", alpha=0.8, label="runs")
        ax.axvline(np.percentile(p, 99), color="r", ls="--", lw=1, label=f"p99 {np.percentile(p, 99):.1f} kg")
        ax.legend(fontsize=8)
    ax.set_xlabel("propellant used [kg]")
    ax.set_ylabel("runs [-]")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"Propellant used ({_count(df, int(p.size))})")
    return _save(fig, path)


PLOTS = {
    "landing_dispersion": landing_dispersion,
    "touchdown_velocity": touchdown_velocity,
    "propellant": propellant_histogram,
}
