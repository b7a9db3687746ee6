"""PNG plots of one run (matplotlib Figures, atlas_sim.figures): each function writes one file.

Every function takes the read bag (bagread.read_bag) and/or the navigation errors
(metrics.nav_errors), writes ``path`` and returns it (or, with ``path`` None, returns the
matplotlib Figure: the Python API's ``Run.plot``), or returns None when the run holds
none of the data it needs (e.g. no GNC telemetry).
"""
from __future__ import annotations

import math

import numpy as np

from atlas_sim.figures import subplots

from atlas_sim.analysis.metrics import downrange_m, tilt_deg

DPI = 80


def _save(fig, path: str | None):
    """Write the figure to ``path`` and close it; with ``path`` None, return the Figure."""
    # fixed margins: tight_layout costs ~0.3 s a figure (it draws every figure twice)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.1, top=0.9, hspace=0.25, wspace=0.3)
    if path is None:
        return fig
    fig.savefig(path, dpi=DPI)
    return path


def _t(d: dict) -> np.ndarray:
    return d["t_ns"] / 1e9


def _shade_phases(ax, segments):
    colors = ("#f0f0ff", "#fff0f0", "#f0fff0", "#fffff0", "#f0ffff", "#fff0ff")
    for k, (name, t0, t1) in enumerate(segments):
        ax.axvspan(t0 / 1e9, t1 / 1e9, color=colors[k % len(colors)], zorder=0, lw=0)


def trajectory(bag: dict, path: str) -> str | None:
    """Altitude [km] versus downrange to the site [km] (truth, and the estimate if present)."""
    tr = bag["topics"].get("/atlas/dke/truth")
    if tr is None or len(tr["t_ns"]) == 0:
        return None
    fig, ax = subplots(figsize=(8, 4))
    ax.plot(downrange_m(tr["r_bl_l_m"]) / 1e3, tr["altitude_m"] / 1e3, label="truth")
    ax.plot([0.0], [0.0], "k^", label="site")
    ax.set_xlabel("downrange from the site [km] (negative: uprange)")
    ax.set_ylabel("altitude [km]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title("Altitude versus downrange")
    return _save(fig, path)


def velocities(bag: dict, path: str, segments=()) -> str | None:
    """Horizontal and vertical velocity relative to the surface [m/s] in L, against time."""
    tr = bag["topics"].get("/atlas/dke/truth")
    if tr is None or len(tr["t_ns"]) == 0:
        return None
    v = tr["v_bl_l_mps"]
    fig, axs = subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axs:
        _shade_phases(ax, segments)
    axs[0].plot(_t(tr), np.hypot(v[:, 0], v[:, 1]), label="horizontal")
    axs[0].set_ylabel("v horizontal [m/s]")
    axs[1].plot(_t(tr), v[:, 2], color="C1", label="vertical (up)")
    axs[1].set_ylabel("v vertical [m/s]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].set_title("Velocity relative to the surface, in L")
    return _save(fig, path)


def attitude(bag: dict, path: str, segments=()) -> str | None:
    """Tilt of +x_B from the local vertical [deg] and body rate [deg/s]."""
    tr = bag["topics"].get("/atlas/dke/truth")
    if tr is None or len(tr["t_ns"]) == 0 or "q_lb" not in tr:
        return None
    fig, axs = subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axs:
        _shade_phases(ax, segments)
    axs[0].plot(_t(tr), tilt_deg(tr["q_lb"]))
    axs[0].set_ylabel("tilt [deg]")
    if "omega_bi_b_radps" in tr:
        axs[1].plot(_t(tr), np.degrees(tr["omega_bi_b_radps"]), lw=0.8)
        axs[1].legend(["x_B", "y_B", "z_B"], fontsize=8)
    axs[1].set_ylabel("body rate [deg/s]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].set_title("Attitude (truth)")
    return _save(fig, path)


def actuators(bag: dict, path: str, segments=()) -> str | None:
    """Commanded throttle per engine (0 when off) and RCS on-time per actuator cycle."""
    T = bag["topics"]
    me, act, rcs = T.get("/atlas/gnc/me_cmd"), T.get("/atlas/act/telemetry"), T.get("/atlas/gnc/rcs_cmd")
    if me is None and act is None and rcs is None:
        return None
    fig, axs = subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axs:
        _shade_phases(ax, segments)
    if me is not None and "throttle" in me:
        on = me["on"].astype(bool) if "on" in me else np.ones_like(me["throttle"], bool)
        for k in range(me["throttle"].shape[1]):
            axs[0].step(_t(me), np.where(on[:, k], me["throttle"][:, k], 0.0), where="post", lw=0.8,
                        label=f"engine {k + 1}")
        axs[0].legend(fontsize=8)
    elif act is not None and "thrust_me_n" in act:
        axs[0].plot(_t(act), act["thrust_me_n"], lw=0.8)
    axs[0].set_ylabel("throttle [-]")
    if act is not None and "rcs_on_time_s" in act:
        axs[1].plot(_t(act), np.nansum(act["rcs_on_time_s"], axis=1), lw=0.8, label="realised (ACT)")
    if rcs is not None and "on_time_s" in rcs:
        axs[1].plot(_t(rcs), np.nansum(rcs["on_time_s"], axis=1), lw=0.6, alpha=0.6, label="commanded (GNC)")
    axs[1].set_ylabel("RCS on-time per cycle,\nall thrusters [s]")
    axs[1].set_xlabel("sim time [s]")
    if axs[1].get_legend_handles_labels()[0]:
        axs[1].legend(fontsize=8)
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].set_title("Main engines and RCS activity")
    return _save(fig, path)


def nav_error(ne: dict | None, path: str, segments=()) -> str | None:
    """Per-axis navigation error with its +-3-sigma envelope: position, velocity (I), attitude (B)."""
    if ne is None:
        return None
    t = ne["t_ns"] / 1e9
    rows = (("dr_i_m", "sigma_r_m", "position error, I [m]", 1.0),
            ("dv_i_mps", "sigma_v_mps", "velocity error, I [m/s]", 1.0),
            ("dtheta_b_rad", "sigma_theta_rad", "attitude error, B [deg]", math.degrees(1.0)))
    fig, axs = subplots(3, 3, figsize=(11, 7), sharex=True)
    for i, (ek, sk, label, k) in enumerate(rows):
        for j in range(3):
            ax = axs[i, j]
            _shade_phases(ax, segments)
            ax.plot(t, ne[ek][:, j] * k, lw=0.7, label="error")
            s = ne[sk][:, j] * k
            if np.isfinite(s).any():
                ax.plot(t, 3 * s, "r--", lw=0.7, label="+-3 sigma")
                ax.plot(t, -3 * s, "r--", lw=0.7)
                lim = np.nanpercentile(np.abs(np.concatenate([ne[ek][:, j] * k, 3 * s])), 99.5) * 1.3
                if np.isfinite(lim) and lim > 0:
                    ax.set_ylim(-lim, lim)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == 0:
                ax.set_title("xyz"[j] + " axis", fontsize=9)
            if i == 2:
                ax.set_xlabel("sim time [s]")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("Navigation error (estimate - truth) against its 3-sigma envelope")
    return _save(fig, path)


def slosh(bag: dict, path: str, segments=()) -> str | None:
    """Slosh mass displacement per main tank (norm) [m]."""
    tr = bag["topics"].get("/atlas/dke/truth")
    x = tr.get("slosh_x_b_m") if tr else None
    if x is None or x.ndim != 2 or x.shape[1] < 3:
        return None
    n = x.shape[1] // 3
    mag = np.linalg.norm(np.nan_to_num(x[:, :3 * n]).reshape(len(x), n, 3), axis=2)
    fig, ax = subplots(figsize=(8, 3.5))
    _shade_phases(ax, segments)
    ax.plot(_t(tr), mag, lw=0.8)
    ax.legend([f"tank {k + 1}" for k in range(n)], fontsize=8)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel("slosh displacement [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title("Propellant slosh")
    return _save(fig, path)


def mass(bag: dict, path: str, segments=()) -> str | None:
    """Total mass (truth), the on-board estimate and the gauged propellant [kg]."""
    T = bag["topics"]
    tr, tel, g = T.get("/atlas/dke/truth"), T.get("/atlas/gnc/telemetry"), T.get("/atlas/act/gauging")
    if tr is None or "mass_kg" not in tr:
        return None
    fig, axs = subplots(2, 1, figsize=(8, 5), sharex=True)
    for ax in axs:
        _shade_phases(ax, segments)
    axs[0].plot(_t(tr), tr["mass_kg"], label="truth")
    if tel is not None and "mass_est_kg" in tel:
        axs[0].plot(_t(tel), tel["mass_est_kg"], "--", label="GNC estimate")
    axs[0].set_ylabel("mass [kg]")
    axs[0].legend(fontsize=8)
    if "propellant_kg" in tr:
        p = np.nan_to_num(tr["propellant_kg"])
        p = p[:, None] if p.ndim == 1 else p
        axs[1].plot(_t(tr), p.sum(axis=1), label="propellant, truth")
    if g is not None and "total_kg" in g:
        axs[1].plot(_t(g), g["total_kg"], ".", ms=2, label="gauged")
    axs[1].set_ylabel("propellant [kg]")
    axs[1].set_xlabel("sim time [s]")
    axs[1].legend(fontsize=8)
    for ax in axs:
        ax.grid(True, alpha=0.3)
    axs[0].set_title("Mass")
    return _save(fig, path)


#: name -> (function, takes nav errors instead of the bag)
PLOTS = {"trajectory": (trajectory, False), "velocities": (velocities, False), "attitude": (attitude, False),
         "actuators": (actuators, False), "nav_error": (nav_error, True), "slosh": (slosh, False),
         "mass": (mass, False)}
