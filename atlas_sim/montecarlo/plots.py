"""Campaign plots (matplotlib Figures, atlas_sim.figures): landing dispersion with 1/2/3-sigma ellipses,
touchdown velocity scatter against the limits, propellant histogram."""
from __future__ import annotations

import numpy as np

from atlas_sim.figures import subplots

from atlas_sim.montecarlo.stats import sigma_ellipse
from atlas_sim.summary import CRITERIA


def _save(fig, path):
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    return path


def landing_dispersion(df, path: str) -> str:
    """Touchdown points in the site frame L (east, north) [m], 1/2/3-sigma ellipses."""
    fig, ax = subplots(figsize=(6, 6))
    xy = df[["td_x_m", "td_y_m"]].to_numpy(float)
    ok = np.all(np.isfinite(xy), axis=1)
    succ = df["success"].to_numpy(bool)
    ax.plot(xy[ok & succ, 0], xy[ok & succ, 1], "o", ms=4, label="success")
    ax.plot(xy[ok & ~succ, 0], xy[ok & ~succ, 1], "rx", ms=6, label="failure")
    if ok.sum() >= 3:
        for k, ls in ((1, "-"), (2, "--"), (3, ":")):
            e = sigma_ellipse(xy[ok], k)
            ax.plot(e[:, 0], e[:, 1], "k", ls=ls, lw=1, label=f"{k}-sigma")
    ax.plot([0], [0], "k^", label="site")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"Landing dispersion ({int(ok.sum())} touchdowns)")
    return _save(fig, path)


def touchdown_velocity(df, path: str) -> str:
    """|v_vertical| against v_horizontal at touchdown, with the criteria limits."""
    fig, ax = subplots(figsize=(6, 5))
    vh = df["td_v_horizontal_mps"].to_numpy(float)
    vv = np.abs(df["td_v_vertical_mps"].to_numpy(float))
    succ = df["success"].to_numpy(bool)
    ax.plot(vh[succ], vv[succ], "o", ms=4, label="success")
    ax.plot(vh[~succ], vv[~succ], "rx", ms=6, label="failure")
    ax.axvline(CRITERIA["v_horizontal_mps"], color="r", ls="--", lw=1, label="limits")
    ax.axhline(CRITERIA["v_vertical_mps"], color="r", ls="--", lw=1)
    ax.set_xlabel("horizontal velocity at touchdown [m/s]")
    ax.set_ylabel("|vertical velocity| at touchdown [m/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Touchdown velocity")
    return _save(fig, path)


def propellant_histogram(df, path: str) -> str:
    """Histogram of the propellant used [kg]."""
    fig, ax = subplots(figsize=(6, 4))
    p = df["propellant_used_kg"].to_numpy(float)
    p = p[np.isfinite(p)]
    if p.size:
        ax.hist(p, bins=max(5, min(40, int(np.sqrt(p.size)) * 2)), color="C0", alpha=0.8)
        ax.axvline(np.percentile(p, 99), color="r", ls="--", lw=1, label="p99")
        ax.legend(fontsize=8)
    ax.set_xlabel("propellant used [kg]")
    ax.set_ylabel("runs")
    ax.grid(True, alpha=0.3)
    ax.set_title("Propellant used")
    return _save(fig, path)


PLOTS = {"landing_dispersion": landing_dispersion, "touchdown_velocity": touchdown_velocity,
         "propellant": propellant_histogram}
