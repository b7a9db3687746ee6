"""Verification campaigns: the sequential test of every requirement, and the report.

Purpose
    ``Verifier`` feeds the finished runs, in run-index order (the contiguous prefix
    0, 1, 2, ... of the runs that finished), to one ``SequentialTest`` per requirement;
    a requirement stops counting when it is decided, and the campaign stops when all
    are. ``write_report`` writes verification.json, report.html and one sensitivity plot
    per requirement, and runs ``./atlas analyze`` on the worst runs whose bags were kept.
Assumptions
    A run that raised or was lost fails every requirement.
"""

from __future__ import annotations

import html
import json
import os

import numpy as np

from atlas_sim.montecarlo.sequential import PENDING, UNDECIDED, VIOLATED, SequentialPlan, SequentialTest

N_WORST = 5
N_ANALYZED = 3


def default_budget(requirements) -> int:
    """Twice the largest zero-failure run count (at least 20)."""
    from atlas_sim.montecarlo.sequential import zero_failure_runs

    return max(20, 2 * max(zero_failure_runs(r.probability, r.confidence) for r in requirements))


def _plans(requirements, budget: int) -> list[SequentialPlan]:
    cache: dict = {}
    out = []
    for r in requirements:
        key = (r.probability, r.confidence)
        if key not in cache:
            cache[key] = SequentialPlan(r.probability, r.confidence, budget)
        out.append(cache[key])
    return out


def describe_plan(requirements, budget: int) -> str:
    """What the campaign will need, stated before it starts."""
    lines = [
        f"atlas mc --verify: {len(requirements)} requirement(s), budget {budget} runs; sequential "
        f"Clopper-Pearson test, run order, error <= 1 - C each way"
    ]
    for r, pl in zip(requirements, _plans(requirements, budget)):
        n0 = pl.zero_failure_runs
        mets = [(f, pl.first_met(f)) for f in range(3)]
        mets = ", ".join(f"{n} runs with {f} failure{'s' if f != 1 else ''}" for f, n in mets if n is not None)
        lines.append(
            f"  {r.describe()}: a zero-failure demonstration needs {n0} runs"
            + ("" if n0 <= budget else f" (more than the budget: --max-runs {n0} or more)")
        )
        lines.append(
            f"    sequential (levels {pl.alpha_met:.3g} met / {pl.alpha_violated:.3g} violated): "
            f"met at {mets or 'no run count within the budget'}; violated as soon as the upper bound "
            f"falls below {r.probability:g}"
        )
    return "\n".join(lines)


class Verifier:
    """The sequential tests of a campaign's requirements over its finished runs."""

    def __init__(self, requirements, budget: int):
        self.requirements = tuple(requirements)
        self.budget = budget
        self.plans = _plans(self.requirements, budget)
        self.tests = [SequentialTest(p) for p in self.plans]
        self.next = 0

    def catch_up(self, done: dict) -> None:
        """Count every run of the contiguous finished prefix not counted yet."""
        while self.next in done and self.next < self.budget and not self.all_decided:
            row = done[self.next]
            for r, t in zip(self.requirements, self.tests):
                t.add(self.next, r.metric.passes(row))
            self.next += 1

    @property
    def all_decided(self) -> bool:
        return all(t.decided for t in self.tests)


def _shown(path: str) -> str:
    """A path as a command line shows it: relative to the working directory when below it."""
    rel = os.path.relpath(os.path.abspath(path))
    return path if rel.startswith("..") else rel


def _rel(path: str | None, out_dir: str) -> str | None:
    return os.path.relpath(path, out_dir) if path else None


def write_report(ver: Verifier, camp, df, rows: list[dict], out_dir: str, interrupted: bool = False) -> dict:
    """verification.json, report.html and the sensitivity plots; returns the verification dict."""
    from atlas_sim.montecarlo import sensitivity

    by_run = {int(r["run"]): r for r in rows}
    order = [int(k) for k in df["run"]] if len(df) else []
    cmd = f"./atlas mc {_shown(camp.path)} --out {_shown(out_dir)} --rerun"
    analyzed: dict[int, str | None] = {}
    reqs = []
    for r, t in zip(ver.requirements, ver.tests):
        passes = np.array([r.metric.passes(by_run[k]) for k in order], bool)
        margin = np.array([r.metric.margin(by_run[k]) for k in order], float)
        has_margin = bool(np.isfinite(margin).any())
        b = t.bounds()
        verdict = t.state if t.state != PENDING else ("undecided (interrupted)" if interrupted else UNDECIDED)
        e = {
            "name": r.name,
            "metric": r.metric.text,
            "probability": r.probability,
            "confidence": r.confidence,
            "zero_failure_runs": t.plan.zero_failure_runs,
            "budget": ver.budget,
            "verdict": verdict,
            "runs_used": t.n,
            "failures": t.failures,
            "lower_bound": b["lower"],
            "upper_bound": b["upper"],
            "bound_text": (f"P >= {b['lower']:.5f}" if verdict != VIOLATED else f"P <= {b['upper']:.5f}")
            + f" at {100 * r.confidence:g} % (one-sided Clopper-Pearson, {t.n} runs)",
            "alpha_met": t.plan.alpha_met,
            "alpha_violated": t.plan.alpha_violated,
            "met_at_zero_failures": t.plan.first_met(0),
            "failing_runs": [{"run": k, "seed": int(by_run[k]["seed"]), "rerun": f"{cmd} {k}"} for k in t.failing_runs],
            "failing_runs_all": int((~passes).sum()),
            "runs_evaluated": int(passes.size),
        }
        # worst runs: failures first, then the smallest margin
        key = [(bool(p), m if np.isfinite(m) else -np.inf) for p, m in zip(passes, margin)]
        worst = sorted(range(len(order)), key=lambda i: key[i])[:N_WORST]
        e["worst_runs"] = []
        for i in worst:
            k = order[i]
            row = by_run[k]
            if passes[i] and not has_margin:
                continue
            bag = row.get("bag") or None
            if bag and k not in analyzed and len(analyzed) < N_ANALYZED:
                analyzed[k] = _analyze(bag, out_dir, k)
            e["worst_runs"].append(
                {
                    "run": k,
                    "seed": int(row["seed"]),
                    "passes": bool(passes[i]),
                    "margin": float(margin[i]) if np.isfinite(margin[i]) else None,
                    "outcome": (row.get("summary") or {}).get("outcome", row.get("status")),
                    "failure_reason": row.get("failure_reason", ""),
                    "bag": _rel(bag, out_dir),
                    "report": _rel(analyzed.get(k), out_dir),
                    "rerun": f"{cmd} {k}",
                }
            )
        rank = sensitivity.rank(df, passes, margin if has_margin else None) if len(df) >= 3 else []
        e["sensitivity"] = rank[:15]
        if rank:
            try:
                e["sensitivity_plot"] = os.path.basename(
                    sensitivity.plot(
                        df,
                        rank,
                        passes,
                        margin if has_margin else None,
                        f"{r.name}: {r.metric.text}",
                        os.path.join(out_dir, f"sensitivity_{r.name}.png"),
                        metric=r.metric.text,
                    )
                )
            except Exception as exc:  # noqa: BLE001 - the verdicts matter more than a plot
                e["plot_error"] = f"{type(exc).__name__}: {exc}"
        reqs.append(e)
    doc = {
        "budget": ver.budget,
        "runs_counted": ver.next,
        "requirements": reqs,
        "method": "sequential one-sided Clopper-Pearson bounds in run order, levels calibrated by exact "
        "boundary-crossing probabilities so that P(met | p <= P) and P(violated | p >= P) are "
        "<= 1 - C within the budget (atlas_sim.montecarlo.sequential)",
    }
    with open(os.path.join(out_dir, "verification.json"), "w") as fh:
        json.dump(doc, fh, indent=1, default=str)
    with open(os.path.join(out_dir, "report.html"), "w") as fh:
        fh.write(_html(doc, camp, out_dir))
    return doc


def _analyze(bag: str, out_dir: str, k: int) -> str | None:
    """./atlas analyze of run k's kept bag into runs/run_K/analysis; the report's path."""
    try:
        from atlas_sim.analysis.cli import analyze_bag

        m = analyze_bag(bag, os.path.join(os.path.dirname(bag), "analysis"))
        rep = [f for f in m.get("files", []) if f.endswith("report.html")]
        return rep[0] if rep else None
    except Exception:  # noqa: BLE001 - a missing report is shown as such
        return None


def render_verdicts(doc: dict, camp, out_dir: str) -> str:
    lines = [f"verification ({doc['runs_counted']} runs counted in run order, budget {doc['budget']}):"]
    for e in doc["requirements"]:
        lines.append(
            f"  {e['name']}: P({e['metric']}) >= {e['probability']:g} @ {e['confidence']:g}: "
            f"{e['verdict'].upper()} after {e['runs_used']} runs, {e['failures']} failures; "
            f"{e['bound_text']}"
        )
        for f in e["failing_runs"][:5]:
            lines.append(f"    failing run {f['run']} (seed {f['seed']}): {f['rerun']}")
        if len(e["failing_runs"]) > 5:
            lines.append(f"    ... {len(e['failing_runs']) - 5} more in verification.json")
        if e.get("sensitivity"):
            top = ", ".join(f"{s['parameter']} ({s['score']:.2f})" for s in e["sensitivity"][:3])
            lines.append(f"    most sensitive: {top}")
    lines.append(f"  report {os.path.join(out_dir, 'report.html')}")
    return "\n".join(lines)


def _html(doc: dict, camp, out_dir: str) -> str:
    esc = html.escape
    parts = [
        f"<html><head><meta charset='utf-8'><title>atlas verification {esc(camp.name)}</title>"
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}.met{color:green}.violated{color:#b00}"
        "</style></head><body>",
        f"<h1>Verification campaign {esc(camp.name)}</h1>",
        f"<p>{doc['runs_counted']} runs counted in run order (budget {doc['budget']}). {esc(doc['method'])}.</p>",
        "<table><tr><th>requirement</th><th>metric</th><th>P @ C</th><th>zero-failure runs</th>"
        "<th>verdict</th><th>runs used</th><th>failures</th><th>bound</th></tr>",
    ]
    for e in doc["requirements"]:
        cls = e["verdict"].split()[0]
        parts.append(
            f"<tr><td>{esc(e['name'])}</td><td><code>{esc(e['metric'])}</code></td>"
            f"<td>{e['probability']:g} @ {e['confidence']:g}</td><td>{e['zero_failure_runs']}</td>"
            f"<td class='{cls}'>{esc(e['verdict'])}</td><td>{e['runs_used']}</td><td>{e['failures']}</td>"
            f"<td>{esc(e['bound_text'])}</td></tr>"
        )
    parts.append("</table>")
    for e in doc["requirements"]:
        parts.append(f"<h2>{esc(e['name'])}: <code>{esc(e['metric'])}</code></h2>")
        if e["failing_runs"]:
            parts.append(
                "<p>Failing runs (counted): "
                + ", ".join(f"{f['run']} (seed {f['seed']})" for f in e["failing_runs"])
                + "</p>"
            )
        if e["worst_runs"]:
            parts.append(
                "<table><tr><th>run</th><th>seed</th><th>passes</th><th>margin</th><th>outcome</th>"
                "<th>bag</th><th>analysis</th><th>rerun</th></tr>"
            )
            for w in e["worst_runs"]:
                bag = f"<a href='{esc(w['bag'])}'>bag</a>" if w["bag"] else "not kept"
                rep = f"<a href='{esc(w['report'])}'>report</a>" if w["report"] else ""
                m = "" if w["margin"] is None else f"{w['margin']:.4g}"
                parts.append(
                    f"<tr><td>{w['run']}</td><td>{w['seed']}</td><td>{w['passes']}</td><td>{m}</td>"
                    f"<td>{esc(str(w['outcome']))}</td><td>{bag}</td><td>{rep}</td>"
                    f"<td><code>{esc(w['rerun'])}</code></td></tr>"
                )
            parts.append("</table>")
        if e.get("sensitivity"):
            parts.append(
                "<h3>Sensitivity of the dispersed parameters</h3><table><tr><th>parameter</th>"
                "<th>score</th><th>AUC</th><th>p</th><th>rho (failure)</th><th>rho (margin)</th>"
                "<th>best split</th></tr>"
            )
            for s in e["sensitivity"]:
                sp = s.get("split")
                spt = f"failures {'above' if sp['failures_above'] else 'below'} {sp['threshold']:.4g}" if sp else ""
                parts.append(
                    f"<tr><td>{esc(s['parameter'])}</td><td>{s['score']:.3f}</td>"
                    f"<td>{s.get('auc', float('nan')):.3f}</td><td>{s.get('p_value', float('nan')):.3g}</td>"
                    f"<td>{s.get('rho_fail', float('nan')):.3f}</td>"
                    f"<td>{s.get('rho_margin', float('nan')):.3f}</td><td>{esc(spt)}</td></tr>"
                )
            parts.append(
                "</table>"
                + (
                    "<p>Ranked on the sampled deviations from the nominal (table columns "
                    "<code>dev:</code>); the split thresholds are deviations.</p>"
                    if e["sensitivity"][0].get("column", "").startswith("dev:")
                    else ""
                )
            )
        if e.get("sensitivity_plot"):
            parts.append(f"<p><img src='{esc(e['sensitivity_plot'])}' style='max-width:100%'></p>")
    for name in ("landing_dispersion", "touchdown_velocity", "propellant"):
        if os.path.exists(os.path.join(out_dir, f"{name}.png")):
            parts.append(f"<img src='{name}.png' style='max-width:32%'>")
    parts.append("</body></html>")
    return "\n".join(parts)
