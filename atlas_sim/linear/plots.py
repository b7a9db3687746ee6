"""Bode and Nichols plots of a loop with its margins and the requirements marked, and the
linearization report.

Conventions
    The phase is wrapped to (-360, 0] deg, where -180 deg is the one critical phase: the
    phase margin (atlas_sim.linear.margins) is the distance of the crossover's phase from it,
    on either side (a phase-stabilised slosh resonance crosses past it), so the requirement
    lines sit at -180 +- PM_min and the margin's mark runs from -180 deg to the curve. A wrap of the phase breaks the trace instead of drawing a vertical
    jump. The gain requirement is the line at -GM_min dB (and +GM_min dB for a loop
    with a downward margin): |L| at the phase crossover must lie beyond it.

Every ``*_figure`` function returns a ``matplotlib.figure.Figure`` (no pyplot, no global
backend); ``bode`` and ``nichols`` write it as a PNG and return the path.
"""

from __future__ import annotations

import html
import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from atlas_sim.linear.requirements import Requirements

DPI = 80
PHASE_LIM_DEG = (-360.0, 0.0)
PHASE_TICKS_DEG = np.arange(-360.0, 1.0, 45.0)


def wrap_phase_deg(phase_deg):
    """Phase [deg] wrapped to (-360, 0]."""
    return -np.mod(-np.asarray(phase_deg, float), 360.0)


def _broken(y, jump: float = 180.0):
    """``y`` with NaN where it jumps by more than ``jump`` (a wrap), so the line breaks."""
    y = np.asarray(y, float).copy()
    y[1:][np.abs(np.diff(y)) > jump] = np.nan
    return y


def _response(L, omega):
    """|L(j w)| [-] and its phase [deg] wrapped to (-360, 0]."""
    import control as ct

    H = np.asarray(ct.frequency_response(L, omega).complex).reshape(-1)
    return np.abs(H), wrap_phase_deg(np.degrees(np.angle(H)))


def crossover_phase_deg(L, margins) -> float:
    """The phase [deg, wrapped to (-360, 0]] at the gain crossover of the phase margin: -180 + PM
    or -180 - PM (a phase-stabilised resonance seen past the critical phase), so the margin's
    mark runs from the critical phase to the curve."""
    _mag, ph = _response(L, [margins.crossover_radps])
    return float(ph[0])


def omega_grid(L, margins) -> np.ndarray:
    """Frequencies [rad/s] around the crossovers, below Nyquist for a sampled loop."""
    ws = [w for w in (margins.crossover_radps, margins.phase_crossover_radps) if math.isfinite(w)]
    lo = min(ws) / 100.0 if ws else 1e-3
    hi = max(ws) * 100.0 if ws else 1e2
    if L.isdtime(strict=True):
        hi = min(hi, math.pi / L.dt * 0.999)
    return np.logspace(math.log10(lo), math.log10(hi), 600)


def _verdict(ok: bool) -> str:
    return "pass" if ok else "FAIL"


def _legend(ax):
    """The legend right of the axes, so no trace is hidden behind it."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False, borderaxespad=0.0)


def bode_figure(L, margins, title: str, req: Requirements | None = None) -> Figure:
    """Bode plot of the open loop ``L`` with its margins and the requirement lines."""
    req = req or Requirements()
    ok = margins.passes(req)
    omega = omega_grid(L, margins)
    mag, ph = _response(L, omega)
    fig = Figure(figsize=(10, 6.5))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    a1.semilogx(omega, 20 * np.log10(mag), color="C0", label="|L(jw)|")
    a1.axhline(0.0, color="k", lw=0.6, label="0 dB")
    a1.axhline(
        -req.gain_margin_min_db,
        color="C3",
        ls=":",
        lw=1.2,
        label=f"GM requirement: |L| <= -{req.gain_margin_min_db:g} dB at -180 deg",
    )
    if math.isfinite(margins.gain_margin_down_db):
        a1.axhline(
            req.gain_margin_min_db,
            color="C1",
            ls=":",
            lw=1.2,
            label=f"downward GM requirement: |L| >= +{req.gain_margin_min_db:g} dB at -180 deg",
        )
    a2.semilogx(omega, _broken(ph), color="C0", label="phase of L(jw)")
    a2.axhline(-180.0, color="k", lw=0.8, label="-180 deg (critical phase)")
    for k, side in enumerate((1.0, -1.0)):
        a2.axhline(
            -180.0 + side * req.phase_margin_min_deg,
            color="C2",
            ls=":",
            lw=1.2,
            label=f"PM requirement: phase outside -180 +- {req.phase_margin_min_deg:g} deg at crossover"
            if k == 0
            else None,
        )
    if math.isfinite(margins.crossover_radps):
        wc = margins.crossover_radps
        for a in (a1, a2):
            a.axvline(wc, color="C2", ls="--", lw=0.8, label=f"gain crossover {wc:.3g} rad/s")
        a2.plot(
            [wc, wc],
            [-180.0, crossover_phase_deg(L, margins)],
            color="C2",
            lw=2.5,
            label=f"PM {margins.phase_margin_deg:.1f} deg (>= {req.phase_margin_min_deg:g}): "
            f"{_verdict(ok['phase_margin'])}",
        )
    if math.isfinite(margins.phase_crossover_radps) and math.isfinite(margins.gain_margin_db):
        wp = margins.phase_crossover_radps
        a1.plot(
            [wp, wp],
            [0.0, -margins.gain_margin_db],
            color="C3",
            lw=2.5,
            label=f"GM {margins.gain_margin_db:.1f} dB at {wp:.3g} rad/s (>= {req.gain_margin_min_db:g}): "
            f"{_verdict(ok['gain_margin'])}",
        )
    a1.set_ylabel("|L| [dB]")
    a2.set_ylabel("phase of L [deg]")
    a2.set_ylim(*PHASE_LIM_DEG)
    a2.set_yticks(PHASE_TICKS_DEG)
    a2.set_xlabel("frequency [rad/s]")
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
        _legend(a)
    a1.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.56, bottom=0.09, top=0.93, hspace=0.08)
    return fig


def nichols_figure(L, margins, title: str, req: Requirements | None = None) -> Figure:
    """Nichols plot of ``L``: the critical point, the requirement exclusion zone, the margins."""
    req = req or Requirements()
    ok = margins.passes(req)
    omega = omega_grid(L, margins)
    mag, ph = _response(L, omega)
    gain_db = 20 * np.log10(mag)
    fig = Figure(figsize=(10, 5.5))
    ax = fig.subplots()
    gm, pm = req.gain_margin_min_db, req.phase_margin_min_deg
    ax.add_patch(
        Rectangle(
            (-180.0 - pm, -gm),
            2 * pm,
            2 * gm,
            facecolor="C3",
            alpha=0.12,
            edgecolor="C3",
            label=f"requirement: keep out (GM {gm:g} dB, PM {pm:g} deg)",
        )
    )
    ax.plot(_broken(ph), gain_db, color="C0", label="L(jw)")
    ax.plot([-180.0], [0.0], "r+", ms=12, mew=2, label="critical point (-180 deg, 0 dB)")
    if math.isfinite(margins.phase_margin_deg):
        ax.plot(
            [-180.0, crossover_phase_deg(L, margins)],
            [0.0, 0.0],
            color="C2",
            lw=2.5,
            label=f"PM {margins.phase_margin_deg:.1f} deg: {_verdict(ok['phase_margin'])}",
        )
    if math.isfinite(margins.gain_margin_db):
        ax.plot(
            [-180.0, -180.0],
            [0.0, -margins.gain_margin_db],
            color="C3",
            lw=2.5,
            label=f"GM {margins.gain_margin_db:.1f} dB: {_verdict(ok['gain_margin'])}",
        )
    ax.set_xlim(*PHASE_LIM_DEG)
    ax.set_xticks(PHASE_TICKS_DEG)
    ax.set_xlabel("open-loop phase [deg]")
    ax.set_ylabel("open-loop gain [dB]")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    ax.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.62, bottom=0.11, top=0.92)
    return fig


def _save(fig: Figure, path: str) -> str:
    fig.savefig(path, dpi=DPI)
    return path


def bode(L, margins, title: str, path: str, req: Requirements | None = None) -> str:
    return _save(bode_figure(L, margins, title, req), path)


def nichols(L, margins, title: str, path: str, req: Requirements | None = None) -> str:
    return _save(nichols_figure(L, margins, title, req), path)


def report(result: dict, files: dict[str, dict[str, str]], title: str) -> str:
    """report.html: one table row a loop and point, pass/fail, links to its plots."""
    e = html.escape
    rows = []
    for pt in result["points"]:
        for name, lp in pt["loops"].items():
            m = lp["margins"]
            ok = all(lp["pass"].values())
            f = files.get(f"{pt['label']}:{name}", {})
            links = " ".join(f'<a href="{e(v)}">{e(k)}</a>' for k, v in f.items())

            def fmt(v, unit):
                return "inf" if v is None else f"{v:.3g} {unit}"

            rows.append(
                f"<tr class={'ok' if ok else 'ko'}><td>{e(pt['label'])}</td><td>{pt['t_s']:.2f}</td>"
                f"<td>{e(pt['phase'])}</td><td>{e(name)}</td><td>{fmt(m['gain_margin_db'], 'dB')}</td>"
                f"<td>{fmt(m['phase_margin_deg'], 'deg')}</td><td>{fmt(m['delay_margin_s'], 's')}</td>"
                f"<td>{fmt(m['crossover_radps'], 'rad/s')}</td><td>{'pass' if ok else 'FAIL'}</td>"
                f"<td>{links}</td></tr>"
            )
    slosh = []
    for pt in result["points"]:
        for mode in pt.get("slosh_modes", []):
            slosh.append(
                f"<tr><td>{e(pt['label'])}</td><td>{mode['frequency_radps']:.3f}</td>"
                f"<td>{mode['damping']:.3f}</td><td>{mode['ratio_to_attitude_crossover']:.2f}</td></tr>"
            )
    req = result["requirements"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>{e(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} td,th{{padding:2px 8px;border-bottom:1px solid #ddd}}
tr.ko{{background:#fdd}} tr.ok td:nth-child(9){{color:#080}}</style></head><body>
<h1>{e(title)}</h1>
<p>Requirements: gain margin &ge; {req["gain_margin_min_db"]} dB, phase margin &ge; {req["phase_margin_min_deg"]} deg,
delay margin &ge; {req["delay_margin_min_s"]} s. Verdict: <b>{"pass" if result["pass"] else "FAIL"}</b>.</p>
<table><tr><th>point</th><th>t [s]</th><th>phase</th><th>loop</th><th>GM</th><th>PM</th><th>DM</th>
<th>crossover</th><th>verdict</th><th>plots</th></tr>{"".join(rows)}</table>
<h2>Slosh modes against the attitude bandwidth</h2>
<table><tr><th>point</th><th>frequency [rad/s]</th><th>damping</th><th>frequency / attitude crossover</th></tr>
{"".join(slosh)}</table></body></html>"""
