"""Verification requirements of a campaign: a named metric over the run summary, and a
success probability to show at a confidence.

Campaign file (``requirements:``, a list; ``max_runs:`` is the verification budget)::

    max_runs: 600
    requirements:
      - {name: landing, metric: landed within criteria, require: 0.99 @ 0.90}
      - {name: miss, metric: miss_m <= 50, require: 0.9973 @ 0.95}
      - {name: soft, metric: "abs(v_vertical_mps) <= 1.5", probability: 0.99, confidence: 0.9}

Purpose
    A metric is an expression over the figures of one run (``metric_names()``: the
    touchdown figures ``v_vertical_mps``, ``v_horizontal_mps``, ``tilt_deg``,
    ``rate_dps``, ``miss_m``; ``propellant_used_kg``, ``propellant_remaining_kg``;
    navigation errors at the end ``nav_position_m``, ``nav_velocity_mps``,
    ``nav_attitude_deg``; ``t_end_s``, ``diverts_done``; the booleans ``landed`` and
    ``within_criteria``; ``outcome`` as a string). It is parsed once with ``ast`` and
    evaluated by a small interpreter that knows only numbers, strings, these names,
    comparisons, ``and``/``or``/``not``, ``+ - * / **``, conditional expressions and
    the functions abs, min, max, sqrt, hypot: never ``eval``. The phrase ``landed
    within criteria`` stands for ``landed and within_criteria``.
Assumptions
    A run that did not produce a figure the metric needs (no touchdown, a run that
    raised or was lost) fails the requirement. A metric that is a comparison has a
    margin (how far the run is from the limit, positive when it passes) used to rank
    the worst runs and the sensitivities.
"""

from __future__ import annotations

import ast
import math
import operator
import re
from dataclasses import dataclass
from typing import Any
from collections.abc import Mapping

from atlas_core.config import ConfigError, check_keys
from atlas_sim.analysis.faults import table_columns as fault_columns

TD = ("v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "miss_m")
_FUNCS = {"abs": abs, "min": min, "max": max, "sqrt": math.sqrt, "hypot": math.hypot}
_BIN = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
}
_CMP = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}
_PHRASE = re.compile(r"\blanded\s+within\s+(the\s+)?criteria\b")
MAX_EXPR_CHARS = 500


class Missing(Exception):
    """A figure the metric needs is absent from the run."""


def metric_values(row: Mapping[str, Any]) -> dict[str, Any]:
    """The names a metric may use, from a campaign row (runner.run_task) or a run summary."""
    s = row.get("summary", row) if "summary" in row else row
    s = s or {}
    td = s.get("touchdown") or {}
    ne = s.get("nav_error") or {}
    out: dict[str, Any] = {k: td.get(k) for k in TD}
    out["outcome"] = s.get("outcome", row.get("status", "error"))
    out["landed"] = out["outcome"] == "landed"
    out["within_criteria"] = bool(td.get("within_criteria", False)) if td else False
    for k in ("propellant_used_kg", "propellant_remaining_kg", "t_end_s", "diverts_done"):
        out[k] = s.get(k)
    for k in ("position_m", "velocity_mps", "attitude_deg"):
        out[f"nav_{k}"] = ne.get(k)
    # the fault timeline (atlas_sim.analysis.faults): the first fault's detection, and the false alarms
    fc = fault_columns(s.get("faults"))
    for k in ("fault_detected", "fault_latency_s", "fault_isolated_right", "fdir_false_alarms"):
        out[k] = fc[k]
    return out


def metric_names() -> list[str]:
    return sorted(metric_values({"summary": {}}))


class _Eval:
    def __init__(self, names: Mapping[str, Any]):
        self.names = names

    def __call__(self, node):
        m = getattr(self, "_" + type(node).__name__, None)
        if m is None:
            raise ConfigError(f"{type(node).__name__} is not allowed in a metric")
        return m(node)

    def _Expression(self, n):
        return self(n.body)

    def _Constant(self, n):
        if isinstance(n.value, (bool, int, float, str)):
            return n.value
        raise ConfigError(f"constant {n.value!r} is not allowed in a metric")

    def _Name(self, n):
        if n.id in ("True", "False"):
            return n.id == "True"
        if n.id not in self.names:
            raise ConfigError(f"unknown name {n.id!r} (known: {', '.join(metric_names())})")
        v = self.names[n.id]
        if v is None or (isinstance(v, float) and math.isnan(v)):
            raise Missing(n.id)
        return v

    def _UnaryOp(self, n):
        v = self(n.operand)
        if isinstance(n.op, ast.Not):
            return not v
        if isinstance(n.op, ast.USub):
            return -v
        if isinstance(n.op, ast.UAdd):
            return +v
        raise ConfigError("unsupported unary operator in a metric")

    def _BinOp(self, n):
        f = _BIN.get(type(n.op))
        if f is None:
            raise ConfigError(f"operator {type(n.op).__name__} is not allowed in a metric")
        a, b = self(n.left), self(n.right)
        if not all(isinstance(x, (int, float)) for x in (a, b)):
            raise TypeError("arithmetic on a non-number")
        if f is operator.pow and abs(b) > 8:
            raise ConfigError("exponents above 8 are not allowed in a metric")
        return f(a, b)

    def _BoolOp(self, n):
        if isinstance(n.op, ast.And):
            return all(self(v) for v in n.values)
        return any(self(v) for v in n.values)

    def _Compare(self, n):
        left = self(n.left)
        for op, comp in zip(n.ops, n.comparators):
            f = _CMP.get(type(op))
            if f is None:
                raise ConfigError(f"comparison {type(op).__name__} is not allowed in a metric")
            right = self(comp)
            if not f(left, right):
                return False
            left = right
        return True

    def _IfExp(self, n):
        return self(n.body) if self(n.test) else self(n.orelse)

    def _Call(self, n):
        if not isinstance(n.func, ast.Name) or n.func.id not in _FUNCS or n.keywords:
            raise ConfigError(f"only the functions {', '.join(_FUNCS)} may be called in a metric")
        return _FUNCS[n.func.id](*(self(a) for a in n.args))


_ALLOWED = (
    ast.Expression,
    ast.Constant,
    ast.Name,
    ast.Load,
    ast.UnaryOp,
    ast.BinOp,
    ast.BoolOp,
    ast.Compare,
    ast.IfExp,
    ast.Call,
    ast.And,
    ast.Or,
    ast.Not,
    ast.USub,
    ast.UAdd,
    *_BIN,
    *_CMP,
)


def _check_static(tree: ast.AST) -> None:
    """Refuse every construct but the few a metric may use, wherever it stands (also in
    a branch that evaluation would never reach)."""
    known = set(metric_names()) | {"True", "False"}
    for node in ast.walk(tree):
        if not isinstance(node, _ALLOWED):
            raise ConfigError(f"{type(node).__name__} is not allowed in a metric")
        if isinstance(node, ast.Call) and (
            not isinstance(node.func, ast.Name) or node.func.id not in _FUNCS or node.keywords
        ):
            raise ConfigError(f"only the functions {', '.join(_FUNCS)} may be called in a metric")
        if isinstance(node, ast.Name) and node.id not in known and node.id not in _FUNCS:
            raise ConfigError(f"unknown name {node.id!r} (known: {', '.join(metric_names())})")
        if isinstance(node, ast.Constant) and not isinstance(node.value, (bool, int, float, str)):
            raise ConfigError(f"constant {node.value!r} is not allowed in a metric")


@dataclass(frozen=True)
class Metric:
    """A parsed metric expression."""

    text: str
    tree: ast.Expression

    @classmethod
    def parse(cls, text: str, where: str = "metric") -> Metric:
        if not isinstance(text, str) or not text.strip():
            raise ConfigError(f"{where}: expected an expression such as 'miss_m <= 50'")
        if len(text) > MAX_EXPR_CHARS:
            raise ConfigError(f"{where}: expression longer than {MAX_EXPR_CHARS} characters")
        src = _PHRASE.sub("(landed and within_criteria)", text.strip())
        try:
            tree = ast.parse(src, mode="eval")
        except SyntaxError as exc:
            raise ConfigError(f"{where}: {text!r} is not an expression ({exc.msg})") from None
        try:
            _check_static(tree)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        m = cls(text, tree)
        try:  # every name present with a neutral value: the expression must evaluate
            m._evaluate(
                {
                    k: (
                        1.0
                        if k not in ("outcome", "landed", "within_criteria")
                        else ("landed" if k == "outcome" else True)
                    )
                    for k in metric_names()
                }
            )
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
        except (TypeError, ValueError, ZeroDivisionError, OverflowError):
            pass
        return m

    def _evaluate(self, names):
        return _Eval(names)(self.tree)

    def passes(self, row: Mapping[str, Any]) -> bool:
        """True when the run meets the metric; False when not, or when a figure is missing."""
        if row.get("status", "ok") not in ("ok",):
            return False
        try:
            return bool(self._evaluate(metric_values(row)))
        except (Missing, TypeError, ValueError, ZeroDivisionError, OverflowError):
            return False

    def margin(self, row: Mapping[str, Any]) -> float:
        """For ``a <= b`` / ``a < b``: b - a; for ``a >= b`` / ``a > b``: a - b (positive
        passes); NaN for other metrics or missing figures."""
        body = self.tree.body
        if not (isinstance(body, ast.Compare) and len(body.ops) == 1):
            return math.nan
        op = body.ops[0]
        names = metric_values(row)
        try:
            a, b = _Eval(names)(body.left), _Eval(names)(body.comparators[0])
            if isinstance(op, (ast.Lt, ast.LtE)):
                return float(b - a)
            if isinstance(op, (ast.Gt, ast.GtE)):
                return float(a - b)
        except (Missing, TypeError, ValueError, ZeroDivisionError, OverflowError):
            pass
        return math.nan


@dataclass(frozen=True)
class Requirement:
    """A named requirement: ``metric`` met with probability >= ``probability`` at ``confidence``."""

    name: str
    metric: Metric
    probability: float
    confidence: float

    def describe(self) -> str:
        return f"{self.name}: P({self.metric.text}) >= {self.probability:g} @ {self.confidence:g}"


def _prob(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0.0 < float(v) < 1.0):
        raise ConfigError(f"{where}: expected a number strictly between 0 and 1, got {v!r}")
    return float(v)


def parse_require(text, where: str) -> tuple[float, float]:
    """``"0.9973 @ 0.95"`` -> (0.9973, 0.95)."""
    if not isinstance(text, str) or text.count("@") != 1:
        raise ConfigError(f"{where}: expected 'PROBABILITY @ CONFIDENCE', e.g. '0.99 @ 0.90', got {text!r}")
    p, c = (x.strip() for x in text.split("@"))
    try:
        pf, cf = float(p), float(c)
    except ValueError:
        raise ConfigError(f"{where}: expected 'PROBABILITY @ CONFIDENCE', e.g. '0.99 @ 0.90', got {text!r}") from None
    return _prob(pf, where), _prob(cf, where)


REQ_KEYS = {"name", "metric", "require", "probability", "confidence"}


def parse_requirements(raw) -> tuple[Requirement, ...]:
    """The ``requirements:`` list of a campaign file (or a mapping name -> entry)."""
    if raw is None:
        return ()
    if isinstance(raw, Mapping):
        raw = [{"name": k, **(v if isinstance(v, Mapping) else {"metric": v})} for k, v in raw.items()]
    if not isinstance(raw, list):
        raise ConfigError("campaign.requirements: expected a list of {name, metric, require}")
    out, seen = [], set()
    for i, e in enumerate(raw):
        where = f"campaign.requirements[{i}]"
        if not isinstance(e, Mapping):
            raise ConfigError(f"{where}: expected a mapping with name, metric and require")
        check_keys(e, REQ_KEYS, where)
        name = e.get("name", f"req{i}")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name):
            raise ConfigError(f"{where}.name: expected a short identifier, got {name!r}")
        if name in seen:
            raise ConfigError(f"{where}.name: {name!r} appears twice")
        seen.add(name)
        where = f"campaign.requirements.{name}"
        metric = Metric.parse(e.get("metric"), f"{where}.metric")
        if "require" in e:
            if "probability" in e or "confidence" in e:
                raise ConfigError(f"{where}: give either require or probability and confidence")
            p, c = parse_require(e["require"], f"{where}.require")
        else:
            if "probability" not in e or "confidence" not in e:
                raise ConfigError(f"{where}: require ('0.99 @ 0.90') or probability and confidence are required")
            p, c = _prob(e["probability"], f"{where}.probability"), _prob(e["confidence"], f"{where}.confidence")
        out.append(Requirement(name, metric, p, c))
    return tuple(out)
