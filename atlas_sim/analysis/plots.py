"""The standard figures of one run (matplotlib Figures, atlas_sim.figures).

Purpose
    Every function takes the read bag (bagread.read_bag) or the navigation errors
    (metrics.nav_errors), writes ``path`` and returns it (or, with ``path`` None, returns
    the Figure: the Python API's ``Run.plot``; ``fig`` draws into a given Figure), or
    returns None when the run holds none of the data it needs (e.g. no GNC telemetry).
Conventions
    Positions and velocities in the site frame L (east, north, up, origin on the site),
    attitude errors and rates in body axes B. Each axis is drawn in the unit that suits
    its data (``scale``: km for a 30 km descent, m for a 250 m terminal one, cm/s or
    arcsec for small errors), named in its label. Phases (GncTelemetry.mode_name) are
    shaded in one colour per phase name, with one legend for them on every time plot;
    traces that overlap (engines flying the same throttle, commanded and realised RCS)
    differ in line style, width or markers so that the one below stays visible.
    Margins are fixed in inches per figure (room for ticks, labels, titles and the legends
    under the axes) rather than computed by a layout engine, which would draw each figure
    twice; tests/test_plots.py checks on a real run that no text leaves the canvas.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_sim.analysis.metrics import downrange_m, tilt_deg
from atlas_sim.figures import subplots

DPI = 80

#: unit -> (divisor, name), largest first: ``scale`` picks the largest the data reaches
UNITS = {
    "m": ((1e3, "km"), (1.0, "m"), (1e-2, "cm"), (1e-3, "mm")),
    "m/s": ((1.0, "m/s"), (1e-2, "cm/s"), (1e-3, "mm/s")),
    "deg": ((1.0, "deg"), (1.0 / 60.0, "arcmin"), (1.0 / 3600.0, "arcsec")),
}

#: phase name -> shading colour (names not listed take the spare colours in order)
PHASE_COLORS = {
    "coast": "#eeeeee",
    "braking": "#dde6ff",
    "pitch_up": "#ffe0cc",
    "approach": "#d9f2d9",
    "terminal": "#fff3bf",
    "touchdown": "#f2d9f2",
    "all": "#f4f4f4",
}
_SPARE_COLORS = ("#d9f2f2", "#f2f2d9", "#e6d9f2", "#f2d9d9")

#: overlapping traces of one quantity: the first drawn widest, the later ones on top of it
STYLES = (dict(ls="-", lw=2.6, alpha=0.55), dict(ls="--", lw=1.6), dict(ls=":", lw=1.4), dict(ls="-.", lw=1.0))


def scale(values, unit: str) -> tuple[float, str]:
    """(divisor, unit name) for showing ``values`` given in ``unit`` (m, m/s or deg).

    The largest unit in which the largest finite magnitude is at least 1 (a 250 m descent
    in m, 30 km in km, 0.004 deg in arcsec); the base unit when there is no data.
    """
    v = np.abs(np.asarray(values, float))
    v = v[np.isfinite(v)]
    peak = float(v.max()) if v.size else 0.0
    base = next(u for u in UNITS[unit] if u[0] == 1.0)
    if peak == 0.0:
        return base
    return next((u for u in UNITS[unit] if peak >= u[0]), UNITS[unit][-1])


def _save(fig, path: str | None):
    """Write the figure to ``path``; with ``path`` None, return the Figure."""
    if path is None:
        return fig
    fig.savefig(path, dpi=DPI)
    return path


def _figure(nrows: int, ncols: int, figsize, fig, margins_in=(0.9, 0.25, 0.6, 0.45), hspace=0.2, wspace=0.3, **kwargs):
    """Figure and axes with margins fixed in inches (left, right, bottom, top): room for the
    tick labels, axis labels and title at any figure size, without a layout engine (which
    draws every figure twice, ~0.3 s each); the figure tests check that nothing is cut."""
    fig, axs = subplots(nrows, ncols, figsize=figsize, fig=fig, **kwargs)
    w, h = figsize
    left, right, bottom, top = margins_in
    fig.subplots_adjust(
        left=left / w, right=1 - right / w, bottom=bottom / h, top=1 - top / h, hspace=hspace, wspace=wspace
    )
    return fig, axs


def _t(d: dict) -> np.ndarray:
    return d["t_ns"] / 1e9


def _phase_color(name: str, order: list[str]) -> str:
    if name in PHASE_COLORS:
        return PHASE_COLORS[name]
    extra = [n for n in order if n not in PHASE_COLORS]
    return _SPARE_COLORS[extra.index(name) % len(_SPARE_COLORS)]


def _shade_phases(fig, axs, segments) -> None:
    """Shade every phase on each time axis; one figure legend entry per phase name."""
    if not segments:
        return
    order = list(dict.fromkeys(name for name, _, _ in segments))
    for ax in np.atleast_1d(axs).ravel():
        for name, t0, t1 in segments:
            ax.axvspan(t0 / 1e9, t1 / 1e9, color=_phase_color(name, order), zorder=0, lw=0)
    from matplotlib.patches import Patch

    handles = [Patch(facecolor=_phase_color(n, order), edgecolor="0.6", lw=0.5, label=f"phase {n}") for n in order]
    legend_in = 0.3  # one row of phase entries under the x label
    fig.subplots_adjust(bottom=fig.subplotpars.bottom + legend_in / fig.get_figheight())
    fig.legend(
        handles=handles,
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncols=len(handles),
        fontsize=8,
        frameon=False,
        handlelength=1.5,
        columnspacing=1.2,
    )


def envelope(y: np.ndarray) -> np.ndarray:
    """Upper envelope of a sawtooth (a sigma that drops at each update and grows between).

    The running maximum over a window of about two update periods, the period being the
    median spacing of the drops; a curve without a repeating drop (a smooth decay) comes
    back unchanged. So the peaks, the sigma just before each update, draw one line.
    """
    y = np.asarray(y, float)
    drops = np.flatnonzero(np.diff(y) < 0)
    period = int(np.median(np.diff(drops))) if len(drops) >= 3 else 1
    if period <= 1:
        return y
    h = period - 1
    padded = np.pad(np.where(np.isfinite(y), y, -np.inf), (h, h), mode="edge")
    out = np.lib.stride_tricks.sliding_window_view(padded, 2 * h + 1).max(axis=1)
    return np.where(np.isfinite(out), out, np.nan)


def _legend(ax, fontsize: int = 8) -> None:
    """The axes' legend in the corner where its traces have the fewest points (a cheap
    ``loc="best"``, which is slow on long traces)."""
    if not ax.get_legend_handles_labels()[0]:
        return
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    pts = [np.column_stack(ln.get_data()).astype(float) for ln in ax.lines if len(ln.get_xdata())]
    xy = np.concatenate(pts) if pts else np.zeros((0, 2))
    u, v = (xy[:, 0] - x0) / ((x1 - x0) or 1.0), (xy[:, 1] - y0) / ((y1 - y0) or 1.0)
    corners = {
        "upper left": (u < 0.4) & (v > 0.6),
        "upper right": (u > 0.6) & (v > 0.6),
        "lower left": (u < 0.4) & (v < 0.4),
        "lower right": (u > 0.6) & (v < 0.4),
    }
    ax.legend(fontsize=fontsize, loc=min(corners, key=lambda c: int(np.count_nonzero(corners[c]))))


def _figure_legend(fig, axs) -> None:
    """One legend under the axes for traces drawn on several of them (one entry per label)."""
    entries = {}
    for ax in axs:
        for h, label in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(label, h)
    fig.subplots_adjust(bottom=fig.subplotpars.bottom + 0.3 / fig.get_figheight())
    fig.legend(
        list(entries.values()),
        list(entries),
        loc="lower center",
        bbox_to_anchor=(0.5, 0.0),
        ncols=len(entries),
        fontsize=8,
        frameon=False,
    )


def _touchdown(bag: dict, tr: dict) -> tuple[np.ndarray, str]:
    """The touchdown point in L [m] (the touchdown event), else the last truth sample."""
    ev = next((e for e in bag.get("events", []) if e["kind"] == "touchdown"), None)
    r = (ev or {}).get("detail", {}).get("r_BL_L_m")
    if r is not None and len(r) == 3:
        return np.asarray(r, float), "touchdown"
    return np.asarray(tr["r_bl_l_m"][-1], float), "end of run"


def trajectory(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """The flown path in the site frame: plan view (east, north), profile (downrange,
    altitude) and a close-up of the touchdown with the miss vector from the target."""
    T = bag["topics"]
    tr, tel = T.get("/atlas/dke/truth"), T.get("/atlas/gnc/telemetry")
    if tr is None or len(tr["t_ns"]) == 0:
        return None
    r = tr["r_bl_l_m"]
    est = tel["r_bl_l_est_m"] if tel is not None and "r_bl_l_est_m" in tel and len(tel["t_ns"]) else None
    target = tel["r_target_l_m"][-1] if tel is not None and "r_target_l_m" in tel and len(tel["t_ns"]) else np.zeros(3)
    r_td, td_label = _touchdown(bag, tr)
    fig, (plan, prof, zoom) = _figure(
        1, 3, (13, 4.6), fig, margins_in=(0.7, 0.2, 0.6, 0.5), wspace=0.28, width_ratios=(1.2, 1.4, 1.0)
    )
    # plan view: east against north, one unit for both axes
    k, u = scale(r[:, :2], "m")
    plan.plot(r[:, 0] / k, r[:, 1] / k, "C0", lw=1.6, label="truth")
    if est is not None:
        plan.plot(est[:, 0] / k, est[:, 1] / k, "C1--", lw=1.0, label="GNC estimate")
    plan.plot([0.0], [0.0], "k^", ms=8, label="site")
    plan.plot([r[0, 0] / k], [r[0, 1] / k], "o", color="C0", mfc="none", label="start")
    span = np.ptp(r[:, :2], axis=0)
    to_scale = span.min() > 0.25 * span.max()  # comparable extents: true proportions
    if to_scale:
        plan.set_aspect("equal", adjustable="datalim")
    plan.set_xlabel(f"east [{u}]")
    plan.set_ylabel(f"north [{u}]")
    plan.set_title("Plan view, site frame" + ("" if to_scale else " (axes not to scale)"))
    # profile: surface arc from the site along the approach against the altitude
    d = downrange_m(r)
    kx, ux = scale(d, "m")
    ky, uy = scale(tr["altitude_m"], "m")
    prof.plot(d / kx, tr["altitude_m"] / ky, "C0", lw=1.6, label="truth")
    prof.plot([0.0], [0.0], "k^", ms=8, label="site")
    prof.set_xlabel(f"downrange from the site [{ux}] (negative: uprange)")
    prof.set_ylabel(f"altitude above the terrain [{uy}]")
    prof.set_title("Profile")
    # close-up: the last of the track, the target and the miss vector
    miss = r_td[:2] - target[:2]
    half = max(1.6 * float(np.hypot(*miss)), 1.6 * float(np.hypot(*target[:2])), 2.0)
    kz, uz = scale([half], "m")
    near = np.all(np.abs(r[:, :2]) <= 1.5 * half, axis=1)
    zoom.plot(r[near, 0] / kz, r[near, 1] / kz, "C0", lw=1.6, label="truth")
    zoom.plot([0.0], [0.0], "k^", ms=8, label="site")
    if np.hypot(*target[:2]) > 1e-6:
        zoom.plot([target[0] / kz], [target[1] / kz], "kx", ms=8, label="target")
    zoom.plot([r_td[0] / kz], [r_td[1] / kz], "s", color="C3", ms=6, label=td_label)
    zoom.annotate(
        "",
        xy=(r_td[0] / kz, r_td[1] / kz),
        xytext=(target[0] / kz, target[1] / kz),
        arrowprops=dict(arrowstyle="-|>", color="C3", lw=1.5),
    )
    zoom.set_xlim(-half / kz, half / kz)
    zoom.set_ylim(-half / kz, half / kz)
    zoom.set_aspect("equal", adjustable="box")
    zoom.set_xlabel(f"east [{uz}]")
    zoom.set_ylabel(f"north [{uz}]")
    zoom.set_title(
        f"{td_label}: miss {np.hypot(*miss):.2f} m\n(east {miss[0]:+.2f} m, north {miss[1]:+.2f} m)", fontsize=9
    )
    for ax in (plan, prof, zoom):
        ax.grid(True, alpha=0.3)
    _figure_legend(fig, (plan, prof, zoom))
    return _save(fig, path)


def velocities(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Horizontal and vertical velocity relative to the surface, in L, against time."""
    tr = bag["topics"].get("/atlas/dke/truth")
    if tr is None or len(tr["t_ns"]) == 0:
        return None
    v = tr["v_bl_l_mps"]
    fig, axs = _figure(2, 1, (8, 5.5), fig, sharex=True)
    _shade_phases(fig, axs, segments)
    vh = np.hypot(v[:, 0], v[:, 1])
    k, u = scale(vh, "m/s")
    axs[0].plot(_t(tr), vh / k, label="horizontal speed")
    axs[0].set_ylabel(f"v horizontal [{u}]")
    k, u = scale(v[:, 2], "m/s")
    axs[1].plot(_t(tr), v[:, 2] / k, color="C1", label="vertical (up)")
    axs[1].set_ylabel(f"v vertical [{u}]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axs[0].set_title("Velocity relative to the surface, site frame")
    return _save(fig, path)


def attitude(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Tilt of +x_B from the local vertical and body rate about each body axis."""
    tr = bag["topics"].get("/atlas/dke/truth")
    if tr is None or len(tr["t_ns"]) == 0 or "q_lb" not in tr:
        return None
    fig, axs = _figure(2, 1, (8, 5.5), fig, sharex=True)
    _shade_phases(fig, axs, segments)
    axs[0].plot(_t(tr), tilt_deg(tr["q_lb"]), label="tilt of +x_B from up")
    axs[0].set_ylabel("tilt [deg]")
    if "omega_bi_b_radps" in tr:
        w = np.degrees(tr["omega_bi_b_radps"])
        for j in range(3):
            axs[1].plot(_t(tr), w[:, j], lw=0.8, label="xyz"[j] + "_B")
    axs[1].set_ylabel("body rate [deg/s]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axs[0].set_title("Attitude (truth)")
    return _save(fig, path)


def actuators(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Commanded throttle per engine (0 when off) and RCS on-time per actuator cycle,
    commanded (GNC) and realised (ACT)."""
    T = bag["topics"]
    me, act, rcs = T.get("/atlas/gnc/me_cmd"), T.get("/atlas/act/telemetry"), T.get("/atlas/gnc/rcs_cmd")
    if me is None and act is None and rcs is None:
        return None
    fig, axs = _figure(2, 1, (8, 5.5), fig, margins_in=(1.05, 0.25, 0.6, 0.45), sharex=True)
    _shade_phases(fig, axs, segments)
    if me is not None and "throttle" in me:
        on = me["on"].astype(bool) if "on" in me else np.ones_like(me["throttle"], bool)
        for k in range(me["throttle"].shape[1]):
            axs[0].step(
                _t(me),
                np.where(on[:, k], me["throttle"][:, k], 0.0),
                where="post",
                color=f"C{k}",
                label=f"engine {k + 1}",
                **STYLES[k % len(STYLES)],
            )
        axs[0].set_ylabel("throttle, commanded [-]")
    elif act is not None and "thrust_me_n" in act:
        for k in range(act["thrust_me_n"].shape[1]):
            axs[0].plot(
                _t(act), act["thrust_me_n"][:, k], color=f"C{k}", label=f"engine {k + 1}", **STYLES[k % len(STYLES)]
            )
        axs[0].set_ylabel("thrust, realised [N]")
    if rcs is not None and "on_time_s" in rcs:
        axs[1].step(
            _t(rcs),
            np.nansum(rcs["on_time_s"], axis=1),
            where="post",
            color="C0",
            lw=2.6,
            alpha=0.45,
            label="commanded (GNC)",
        )
    if act is not None and "rcs_on_time_s" in act:
        axs[1].plot(
            _t(act),
            np.nansum(act["rcs_on_time_s"], axis=1),
            ls="none",
            marker=".",
            ms=3,
            color="C3",
            label="realised (ACT)",
        )
    axs[1].set_ylabel("RCS on-time per cycle,\nall thrusters [s]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axs[0].set_title("Main engines and RCS activity")
    return _save(fig, path)


#: nav_error rows: error key, sigma key, quantity, frame words, unit, factor to that unit, axis names
NAV_ROWS = (
    ("dr_l_m", "sigma_r_l_m", "position error", "site", "m", 1.0, ("east", "north", "up")),
    ("dv_l_mps", "sigma_v_l_mps", "velocity error", "site", "m/s", 1.0, ("east", "north", "up")),
    (
        "dtheta_b_rad",
        "sigma_theta_rad",
        "attitude error",
        "body",
        "deg",
        math.degrees(1.0),
        ("about x_B", "about y_B", "about z_B"),
    ),
)


def nav_error(ne: dict | None, path: str | None, segments=(), fig=None) -> str | None:
    """Per-axis navigation error (estimate - truth) and its +-3-sigma envelope: position
    and velocity in the site frame (east, north, up), attitude in body axes."""
    if ne is None:
        return None
    t = ne["t_ns"] / 1e9
    fig, axs = _figure(3, 3, (12, 8), fig, margins_in=(0.9, 0.2, 0.6, 0.7), hspace=0.28, wspace=0.22, sharex=True)
    _shade_phases(fig, axs, segments)
    for i, (ek, sk, what, frame, unit, k0, names) in enumerate(NAV_ROWS):
        e = ne[ek] * k0
        s = 3.0 * ne.get(sk, np.full_like(e, np.nan)) * k0
        k, u = scale(np.concatenate([e.ravel(), s.ravel()]), unit)
        for j in range(3):
            ax = axs[i, j]
            first = i == 0 and j == 0
            if np.isfinite(s[:, j]).any():
                # the sigma drops at each update and grows between; drawn as the peak in each
                # time bin, the sawtooth reads as its envelope instead of a solid band
                se = envelope(s[:, j])
                ax.fill_between(
                    t,
                    -se / k,
                    se / k,
                    color="0.55",
                    alpha=0.22,
                    lw=0,
                    zorder=1,
                    label="+-3 sigma (filter, peak)" if first else "_nolegend_",
                )
                lim = np.nanpercentile(np.abs(np.concatenate([e[:, j], s[:, j]])), 99.5) * 1.3 / k
                if np.isfinite(lim) and lim > 0:
                    ax.set_ylim(-lim, lim)
            ax.plot(t, e[:, j] / k, color="C0", lw=0.8, zorder=2, label="error" if first else "_nolegend_")
            ax.grid(True, alpha=0.3)
            ax.set_title(names[j], fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{what}, {frame} [{u}]", fontsize=9)
            if i == 2:
                ax.set_xlabel("sim time [s]")
    _legend(axs[0, 0], fontsize=7)
    src = ne.get("sigma_l_source")
    note = {"diagonal": " (site-frame sigma from the covariance diagonal)", "covariance": ""}.get(src, "")
    fig.suptitle("Navigation error (estimate - truth) against its 3-sigma envelope" + note, fontsize=11)
    return _save(fig, path)


def slosh(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Slosh mass displacement per main tank (norm)."""
    tr = bag["topics"].get("/atlas/dke/truth")
    x = tr.get("slosh_x_b_m") if tr else None
    if x is None or x.ndim != 2 or x.shape[1] < 3:
        return None
    n = x.shape[1] // 3
    mag = np.linalg.norm(np.nan_to_num(x[:, : 3 * n]).reshape(len(x), n, 3), axis=2)
    fig, ax = _figure(1, 1, (8, 4), fig)
    _shade_phases(fig, ax, segments)
    k, u = scale(mag, "m")
    for j in range(n):
        ax.plot(_t(tr), mag[:, j] / k, color=f"C{j}", label=f"tank {j + 1}", **STYLES[j % len(STYLES)])
    _legend(ax)
    ax.set_xlabel("sim time [s]")
    ax.set_ylabel(f"slosh displacement [{u}]")
    ax.grid(True, alpha=0.3)
    ax.set_title("Propellant slosh")
    return _save(fig, path)


def mass(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Total mass (truth) and the on-board estimate; propellant (truth) and gauged [kg]."""
    T = bag["topics"]
    tr, tel, g = T.get("/atlas/dke/truth"), T.get("/atlas/gnc/telemetry"), T.get("/atlas/act/gauging")
    if tr is None or "mass_kg" not in tr:
        return None
    fig, axs = _figure(2, 1, (8, 5.5), fig, sharex=True)
    _shade_phases(fig, axs, segments)
    axs[0].plot(_t(tr), tr["mass_kg"], lw=2.4, alpha=0.6, label="truth")
    if tel is not None and "mass_est_kg" in tel:
        axs[0].plot(_t(tel), tel["mass_est_kg"], "--", lw=1.2, label="GNC estimate")
    axs[0].set_ylabel("mass [kg]")
    if "propellant_kg" in tr:
        p = np.nan_to_num(tr["propellant_kg"])
        p = p[:, None] if p.ndim == 1 else p
        axs[1].plot(_t(tr), p.sum(axis=1), lw=2.4, alpha=0.6, label="propellant, truth")
    if g is not None and "total_kg" in g:
        axs[1].plot(_t(g), g["total_kg"], ".", ms=3, color="C3", label="gauged")
    axs[1].set_ylabel("propellant [kg]")
    axs[1].set_xlabel("sim time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axs[0].set_title("Mass")
    return _save(fig, path)


#: name -> (function, takes nav errors instead of the bag)
PLOTS = {
    "trajectory": (trajectory, False),
    "velocities": (velocities, False),
    "attitude": (attitude, False),
    "actuators": (actuators, False),
    "nav_error": (nav_error, True),
    "slosh": (slosh, False),
    "mass": (mass, False),
}
