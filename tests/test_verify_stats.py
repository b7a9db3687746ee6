"""Verification statistics: zero-failure run counts, Clopper-Pearson boundaries, the
sequential test's error rates (exact and over simulated outcome streams), and the
requirement expressions of campaign files."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from scipy.stats import beta

from atlas_core.config import ConfigError
from atlas_sim.montecarlo import sequential as S
from atlas_sim.montecarlo.requirements import Metric, parse_requirements


# ------------------------------------------------------------------ run counts
@pytest.mark.parametrize(
    "p, c, n",
    [(0.99, 0.90, 230), (0.9973, 0.95, 1109), (0.95, 0.95, 59), (0.90, 0.90, 22), (0.999, 0.99, 4603), (0.5, 0.9, 4)],
)
def test_zero_failure_run_counts(p, c, n):
    # n = ceil(ln(1 - C) / ln(P)): the smallest n with P^n <= 1 - C
    assert S.zero_failure_runs(p, c) == n
    assert p**n <= 1 - c < p ** (n - 1)


def test_zero_failure_count_is_where_the_lower_bound_reaches_p():
    # the one-sided CP lower bound with no failure is (1 - C)^(1/n): it reaches P first at n0
    n0 = S.zero_failure_runs(0.99, 0.90)
    assert S.lower_bound(n0, n0, 0.90) >= 0.99 > S.lower_bound(n0 - 1, n0 - 1, 0.90)
    assert S.lower_bound(n0, n0, 0.90) == pytest.approx(0.10 ** (1 / n0))


def test_bad_probability_refused():
    with pytest.raises(ValueError):
        S.zero_failure_runs(1.0, 0.9)
    with pytest.raises(ValueError):
        S.SequentialPlan(0.9, 0.0, 10)


# ------------------------------------------------------------------ boundaries
@pytest.mark.parametrize("p, alpha", [(0.99, 0.1), (0.9, 0.05), (0.5, 0.1), (0.9973, 0.05)])
def test_boundaries_equal_the_clopper_pearson_bounds(p, alpha):
    # f_met[n]: the most failures for which the CP lower bound (level 1 - alpha) is >= p;
    # f_vio[n]: the fewest for which the CP upper bound is < p, computed here from beta
    n_max = 300
    fm, fv = S.met_failures(p, alpha, n_max), S.violated_failures(p, alpha, n_max)
    for n in range(1, n_max + 1, 7):
        lo = [beta.ppf(alpha, n - f, f + 1) if f < n else 0.0 for f in range(n + 1)]
        hi = [beta.ppf(1 - alpha, n - f + 1, f) if f > 0 else 1.0 for f in range(n + 1)]
        want_m = max([f for f in range(n + 1) if lo[f] >= p - 1e-12], default=-1)
        want_v = min([f for f in range(n + 1) if hi[f] < p - 1e-12], default=n + 1)
        assert fm[n] == want_m, n
        assert fv[n] == want_v, n


def _simulate(plan: S.SequentialPlan, p_true: float, streams: int, seed: int) -> tuple[float, float, float]:
    """(P(met), P(violated), mean runs) over simulated streams fed run by run."""
    rng = np.random.default_rng(seed)
    met = vio = 0
    runs = 0
    for _ in range(streams):
        t = S.SequentialTest(plan)
        outcomes = rng.random(plan.budget) < p_true
        for k, ok in enumerate(outcomes):
            if t.add(k, bool(ok)) != S.PENDING:
                break
        met += t.state == S.MET
        vio += t.state == S.VIOLATED
        runs += t.n
    return met / streams, vio / streams, runs / streams


@pytest.mark.parametrize("p, c, budget", [(0.9, 0.9, 120), (0.5, 0.95, 60)])
def test_error_rates_at_the_boundary_are_within_the_confidence(p, c, budget):
    # GIVEN streams whose true success probability is exactly P (the worst case of both errors)
    plan = S.SequentialPlan(p, c, budget)
    oc = plan.operating_characteristic(p)
    # THEN the exact probabilities of a wrong verdict are at most 1 - C each ...
    assert oc["p_met"] <= 1 - c + 1e-9 and oc["p_violated"] <= 1 - c + 1e-9
    # ... and 4000 simulated streams agree with the exact figures within 4 standard errors
    n = 4000
    pm, pv, runs = _simulate(plan, p, n, seed=1)
    for sim, exact in ((pm, oc["p_met"]), (pv, oc["p_violated"])):
        assert abs(sim - exact) < 4 * math.sqrt(exact * (1 - exact) / n) + 1e-3
    assert abs(runs - oc["expected_runs"]) < 0.05 * oc["expected_runs"]


def test_repeated_fixed_level_looks_would_inflate_the_error():
    # the reason for the calibration: checking the 90 % bound after every run declares a
    # p = 0.99 stream met far more often than 10 % of the time within 1000 runs
    p, a, n = 0.99, 0.10, 1000
    naive = S.crossing_probabilities(p, S.met_failures(p, a, n), np.arange(n + 1) + 1)[0]
    assert naive > 0.15
    plan = S.SequentialPlan(p, 0.90, n)
    assert plan.alpha_met < a and plan.operating_characteristic(p)["p_met"] <= a + 1e-9


@pytest.mark.parametrize("p_true, expect", [(0.995, S.MET), (0.95, S.VIOLATED)])
def test_clear_cases_are_decided_correctly_and_early(p_true, expect):
    # GIVEN P = 0.98 @ 0.9 with a budget of 600: a stream at 0.995 is shown met, one at
    # 0.95 violated, in most streams, with far fewer runs than the budget for the violation
    plan = S.SequentialPlan(0.98, 0.90, 600)
    oc = plan.operating_characteristic(p_true)
    pm, pv, runs = _simulate(plan, p_true, 1500, seed=2)
    got = pm if expect == S.MET else pv
    assert got > 0.75 and abs(got - (oc["p_met"] if expect == S.MET else oc["p_violated"])) < 0.05
    assert (pv if expect == S.MET else pm) < 0.01
    if expect == S.VIOLATED:
        assert runs < 200


def test_zero_failure_stream_is_met_at_the_calibrated_count_and_never_before():
    plan = S.SequentialPlan(0.99, 0.90, 460)
    n_met = plan.first_met(0)
    assert n_met >= S.zero_failure_runs(0.99, 0.90)
    t = S.SequentialTest(plan)
    states = [t.add(k, True) for k in range(n_met)]
    assert states[-1] == S.MET and all(s == S.PENDING for s in states[:-1])
    assert t.bounds()["lower"] >= 0.99  # the stated-confidence bound is reached too


def test_budget_ends_undecided():
    plan = S.SequentialPlan(0.9, 0.9, 30)
    t = S.SequentialTest(plan)
    rng = np.random.default_rng(3)
    for k in range(30):
        t.add(k, bool(rng.random() < 0.9) if k % 10 else False)
    assert t.state in (S.UNDECIDED, S.VIOLATED, S.MET) and t.n <= 30
    t2 = S.SequentialTest(plan)
    for k in range(30):  # exactly 1 failure in 10: neither shown within 30 runs
        t2.add(k, k % 10 != 0)
    assert t2.state == S.UNDECIDED and t2.n == 30 and t2.failing_runs == [0, 10, 20]


# ------------------------------------------------------------------ requirement expressions
def _row(**td):
    s = {
        "outcome": "landed",
        "touchdown": {
            "v_vertical_mps": -1.0,
            "v_horizontal_mps": 0.1,
            "tilt_deg": 1.0,
            "rate_dps": 0.5,
            "miss_m": 30.0,
            "within_criteria": True,
            **td,
        },
        "propellant_remaining_kg": 120.0,
        "nav_error": {"position_m": 2.0, "velocity_mps": 0.1, "attitude_deg": 0.1},
    }
    return {"status": "ok", "summary": s}


def test_metrics_evaluate_over_the_summary():
    assert Metric.parse("miss_m <= 50").passes(_row())
    assert not Metric.parse("miss_m <= 50").passes(_row(miss_m=51.0))
    assert Metric.parse("abs(v_vertical_mps) <= 1.5").passes(_row())
    assert not Metric.parse("abs(v_vertical_mps) <= 1.5").passes(_row(v_vertical_mps=-1.6))
    assert Metric.parse("landed within criteria").passes(_row())
    assert not Metric.parse("landed within criteria").passes(_row(within_criteria=False))
    assert Metric.parse("outcome == 'landed' and nav_position_m < 5 and propellant_remaining_kg > 100").passes(_row())
    assert Metric.parse("hypot(v_horizontal_mps, 0.0) < 0.5 or tilt_deg > 10").passes(_row())


def test_margin_and_missing_figures():
    m = Metric.parse("miss_m <= 50")
    assert m.margin(_row()) == pytest.approx(20.0)
    assert Metric.parse("propellant_remaining_kg >= 100").margin(_row()) == pytest.approx(20.0)
    crashed = {"status": "ok", "summary": {"outcome": "crashed", "touchdown": None}}
    assert not m.passes(crashed) and math.isnan(m.margin(crashed))  # no touchdown: fails
    assert not m.passes({"status": "lost", "summary": None})


@pytest.mark.parametrize(
    "expr, msg",
    [
        ("__import__('os').system('true')", "only the functions"),
        ("miss_m.real > 0", "Attribute"),
        ("(lambda: 1)() == 1", "only the functions"),
        ("1 if (lambda: 1) else 2", "Lambda"),
        ("False and __import__('os')", "only the functions"),
        ("[x for x in (1,)] == 1", "ListComp"),
        ("mis_m <= 50", "unknown name 'mis_m'"),
        ("miss_m <=", "not an expression"),
        ("open('/etc/passwd')", "only the functions"),
    ],
)
def test_unsafe_or_wrong_expressions_refused(expr, msg):
    with pytest.raises(ConfigError, match=msg):
        Metric.parse(expr, "campaign.requirements.r.metric")


def test_requirement_entries():
    reqs = parse_requirements(
        [
            {"name": "miss", "metric": "miss_m <= 50", "require": "0.9973 @ 0.95"},
            {"name": "soft", "metric": "abs(v_vertical_mps) <= 1.5", "probability": 0.99, "confidence": 0.9},
        ]
    )
    assert [(r.name, r.probability, r.confidence) for r in reqs] == [("miss", 0.9973, 0.95), ("soft", 0.99, 0.9)]
    for bad, msg in (
        ([{"name": "a", "metric": "miss_m < 1", "require": "0.99"}], "PROBABILITY @ CONFIDENCE"),
        ([{"name": "a", "metric": "miss_m < 1", "require": "1.2 @ 0.9"}], "between 0 and 1"),
        ([{"name": "a", "metric": "miss_m < 1"}], "require"),
        ([{"name": "a", "metric": "miss_m < 1", "require": "0.9 @ 0.9", "conf": 1}], "unknown key"),
        ([{"name": "a", "metric": "miss_m < 1", "require": "0.9 @ 0.9"}] * 2, "twice"),
    ):
        with pytest.raises(ConfigError, match=msg):
            parse_requirements(bad)


def test_sensitivity_finds_the_parameter_that_separates_failures():
    import pandas as pd

    from atlas_sim.montecarlo.sensitivity import rank

    # GIVEN 200 runs whose failures happen when parameter a > 1.5 (b is noise)
    rng = np.random.default_rng(4)
    a, b = rng.normal(0, 1, 200), rng.normal(0, 1, 200)
    df = pd.DataFrame({"d:a": a, "d:b": b, "run": range(200)})
    passes = a <= 1.5
    r = rank(df, passes, margin=1.5 - a + 0.01 * b)
    assert r[0]["parameter"] == "a" and r[0]["auc"] > 0.95 and r[0]["p_value"] < 1e-6
    assert r[0]["split"]["failures_above"] and abs(r[0]["split"]["threshold"] - 1.5) < 0.2
    assert r[1]["parameter"] == "b" and r[1]["score"] < 0.5


def test_sensitivity_ranks_on_the_sampled_deviations(tmp_path):
    import pandas as pd

    from atlas_sim.montecarlo.sensitivity import plot, rank

    # GIVEN a table with absolute values far from zero and their deviations beside them
    # (a: 658090 m + N(0, 2); failures when its deviation exceeds 3 m)
    rng = np.random.default_rng(5)
    dev = rng.normal(0, 2.0, 200)
    df = pd.DataFrame({"d:a": 658090.0 + dev, "dev:a": dev, "d:c": "x", "dev:c": "x", "run": range(200)})
    passes = dev <= 3.0
    r = rank(df, passes)
    # THEN the ranking is on the deviation: the split threshold reads as a deviation
    assert [e["column"] for e in r] == ["dev:a"] and r[0]["parameter"] == "a"
    assert abs(r[0]["split"]["threshold"] - 3.0) < 0.5
    assert os.path.getsize(plot(df, r, passes, None, "t", str(tmp_path / "s.png"))) > 1000


def test_sensitivity_ranks_a_categorical_fault_parameter_one_value_against_the_rest(tmp_path):
    import pandas as pd

    from atlas_sim.montecarlo.sensitivity import plot, rank

    # GIVEN 240 runs of "one thruster stuck off, which one uniform": the runs fail when it is
    # thruster 3 (9 of its 10 runs), and a numeric parameter is noise
    rng = np.random.default_rng(6)
    unit = np.array([f"rcs.{j}" for j in rng.integers(0, 24, 240)])
    noise = rng.normal(0, 1, 240)
    fail = (unit == "rcs.3") & (rng.random(240) < 0.9)
    df = pd.DataFrame({"d:faults.0.unit": unit, "dev:faults.0.unit": unit, "dev:x": noise, "run": range(240)})
    r = rank(df, ~fail)
    # THEN thruster 3 ranks first, one value against the rest, and the others far below
    assert r[0]["column"] == "dev:faults.0.unit=rcs.3" and r[0]["auc"] > 0.9 and r[0]["p_value"] < 1e-6
    assert r[0]["split"]["failures_above"] and r[0]["split"]["fail_fraction_above"] > 0.8
    assert all(e["score"] < 0.3 for e in r[1:])
    assert os.path.getsize(plot(df, r, ~fail, None, "t", str(tmp_path / "s.png"))) > 1000


def test_sensitivity_figure_reads_at_a_glance():
    import pandas as pd

    from atlas_sim.montecarlo.sensitivity import plot, rank, unit_of
    from tests.figcheck import assert_reads_at_a_glance, draw

    # GIVEN a ranked table against the margin of a velocity requirement
    rng = np.random.default_rng(2)
    dev = rng.normal(0, 2.0, 60)
    df = pd.DataFrame(
        {
            "d:vehicle.dry_mass_kg": 800.0 + dev,
            "dev:vehicle.dry_mass_kg": dev,
            "dev:x.dr_L_m[1]": rng.normal(0, 1, 60),
            "run": range(60),
        }
    )
    margin = 1.5 - np.abs(0.9 + 0.1 * dev)
    r = rank(df, margin > 0, margin)
    fig, renderer = draw(
        plot(df, r, margin > 0, margin, "soft: abs(v_vertical_mps) < 1.5", None, metric="abs(v_vertical_mps) < 1.5")
    )
    # THEN units in every label (kg for the mass, m/s for the margin), nothing cut, a legend per trace
    assert_reads_at_a_glance(fig, renderer, "sensitivity")
    assert "[kg]" in fig.axes[1].get_xlabel() and "[m/s]" in fig.axes[1].get_ylabel()
    assert (unit_of("dr_L_m[0]"), unit_of("x.angle_deg"), unit_of("v_vertical_mps"), unit_of("seed")) == (
        "m",
        "deg",
        "m/s",
        "-",
    )
