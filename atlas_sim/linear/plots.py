"""Bode and Nichols plots of a loop with its margins marked, and the linearization report.

Every plot function writes one PNG (matplotlib Figures, atlas_sim.figures) and returns its path.
"""
from __future__ import annotations

import html
import math

import numpy as np

from atlas_sim.figures import subplots

DPI = 80


def _response(L, omega):
    import control as ct
    resp = ct.frequency_response(L, omega)
    mag = np.abs(np.asarray(resp.response).reshape(-1))
    phase = np.unwrap(np.angle(np.asarray(resp.response).reshape(-1)))
    return mag, np.degrees(phase)


def omega_grid(L, margins) -> np.ndarray:
    """Frequencies [rad/s] around the crossovers, below Nyquist for a sampled loop."""
    ws = [w for w in (margins.crossover_radps, margins.phase_crossover_radps) if math.isfinite(w)]
    lo = min(ws) / 100.0 if ws else 1e-3
    hi = max(ws) * 100.0 if ws else 1e2
    if L.isdtime(strict=True):
        hi = min(hi, math.pi / L.dt * 0.999)
    return np.logspace(math.log10(lo), math.log10(hi), 600)


def bode(L, margins, title: str, path: str) -> str:
    omega = omega_grid(L, margins)
    mag, ph = _response(L, omega)
    fig, (a1, a2) = subplots(2, 1, figsize=(8, 6), sharex=True)
    a1.semilogx(omega, 20 * np.log10(mag))
    a1.axhline(0.0, color="k", lw=0.6)
    a2.semilogx(omega, ph)
    a2.axhline(-180.0, color="k", lw=0.6)
    if math.isfinite(margins.crossover_radps):
        wc = margins.crossover_radps
        a1.axvline(wc, color="C2", ls="--", lw=0.8)
        a2.axvline(wc, color="C2", ls="--", lw=0.8)
        a2.annotate(f"PM {margins.phase_margin_deg:.1f} deg", (wc, -180.0 + margins.phase_margin_deg),
                    color="C2", xytext=(5, 5), textcoords="offset points")
        a2.plot([wc, wc], [-180.0, -180.0 + margins.phase_margin_deg], color="C2", lw=2)
    if math.isfinite(margins.phase_crossover_radps) and math.isfinite(margins.gain_margin_db):
        wp = margins.phase_crossover_radps
        a1.plot([wp, wp], [0.0, -margins.gain_margin_db], color="C3", lw=2)
        a1.annotate(f"GM {margins.gain_margin_db:.1f} dB", (wp, -margins.gain_margin_db), color="C3",
                    xytext=(5, -12), textcoords="offset points")
    a1.set_ylabel("|L| [dB]")
    a2.set_ylabel("angle L [deg]")
    a2.set_xlabel("frequency [rad/s]")
    for a in (a1, a2):
        a.grid(True, which="both", alpha=0.3)
    a1.set_title(title)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.1, top=0.93, hspace=0.1)
    fig.savefig(path, dpi=DPI)
    return path


def nichols(L, margins, title: str, path: str) -> str:
    omega = omega_grid(L, margins)
    mag, ph = _response(L, omega)
    # shift the phase so that the critical point sits at -180 deg
    k = np.round((ph[np.argmin(np.abs(mag - 1.0))] + 180.0) / 360.0) if len(ph) else 0.0
    ph = ph - 360.0 * k
    fig, ax = subplots(figsize=(7, 5))
    ax.plot(ph, 20 * np.log10(mag))
    ax.plot([-180.0], [0.0], "r+", ms=12, mew=2)
    if math.isfinite(margins.phase_margin_deg):
        ax.plot([-180.0, -180.0 + margins.phase_margin_deg], [0.0, 0.0], color="C2", lw=2,
                label=f"PM {margins.phase_margin_deg:.1f} deg")
    if math.isfinite(margins.gain_margin_db):
        ax.plot([-180.0, -180.0], [0.0, -margins.gain_margin_db], color="C3", lw=2,
                label=f"GM {margins.gain_margin_db:.1f} dB")
    ax.set_xlabel("open-loop phase [deg]")
    ax.set_ylabel("open-loop gain [dB]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.1, top=0.92)
    fig.savefig(path, dpi=DPI)
    return path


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
            rows.append(f"<tr class={'ok' if ok else 'ko'}><td>{e(pt['label'])}</td><td>{pt['t_s']:.2f}</td>"
                        f"<td>{e(pt['phase'])}</td><td>{e(name)}</td><td>{fmt(m['gain_margin_db'], 'dB')}</td>"
                        f"<td>{fmt(m['phase_margin_deg'], 'deg')}</td><td>{fmt(m['delay_margin_s'], 's')}</td>"
                        f"<td>{fmt(m['crossover_radps'], 'rad/s')}</td><td>{'pass' if ok else 'FAIL'}</td>"
                        f"<td>{links}</td></tr>")
    slosh = []
    for pt in result["points"]:
        for mode in pt.get("slosh_modes", []):
            slosh.append(f"<tr><td>{e(pt['label'])}</td><td>{mode['frequency_radps']:.3f}</td>"
                         f"<td>{mode['damping']:.3f}</td><td>{mode['ratio_to_attitude_crossover']:.2f}</td></tr>")
    req = result["requirements"]
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>{e(title)}</title>
<style>body{{font-family:sans-serif;margin:2em}} td,th{{padding:2px 8px;border-bottom:1px solid #ddd}}
tr.ko{{background:#fdd}} tr.ok td:nth-child(9){{color:#080}}</style></head><body>
<h1>{e(title)}</h1>
<p>Requirements: gain margin &ge; {req['gain_margin_min_db']} dB, phase margin &ge; {req['phase_margin_min_deg']} deg,
delay margin &ge; {req['delay_margin_min_s']} s. Verdict: <b>{'pass' if result['pass'] else 'FAIL'}</b>.</p>
<table><tr><th>point</th><th>t [s]</th><th>phase</th><th>loop</th><th>GM</th><th>PM</th><th>DM</th>
<th>crossover</th><th>verdict</th><th>plots</th></tr>{''.join(rows)}</table>
<h2>Slosh modes against the attitude bandwidth</h2>
<table><tr><th>point</th><th>frequency [rad/s]</th><th>damping</th><th>frequency / attitude crossover</th></tr>
{''.join(slosh)}</table></body></html>"""
