"""The lockstep schedule: base tick, module and link instants, due counts, stops.

Sim time is integer nanoseconds. Every module runs at ``offset + k * period``; every link
publishes at ``offset + k * period`` (a subset of its producer's instants) and a message
produced at tau is visible to a consumer from ``tau + latency`` on. Within one instant the
modules run in the fixed order DKE -> SEN -> (VIS ->) GNC -> ACT (atlas_core.interfaces.ROLE_ORDER,
VIS an optional role), so a zero-latency message reaches a later module in the same instant,
and an earlier module at its next instant (ACT's profile to DKE, the GNC telemetry to VIS).

Because every module publishes exactly one message per due output topic, the number of
messages a consumer must have received before it steps at t is known in advance: that
count, not a wall-clock wait, is what both run modes use to deliver inputs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from atlas_core.config import ConfigError
from atlas_core.interfaces import ROLE_ORDER

MIN_TICK_NS = 1_000_000  # 1 ms: a finer base tick means the figures do not fit together


class ModuleStep(NamedTuple):
    """One module's step at an instant: what it must publish and the inputs it must have had."""

    module: str
    due_outputs: frozenset[str]
    input_counts: tuple[tuple[str, int], ...]  # (topic, cumulative count due)


def _count_upto(x: int, offset: int, period: int) -> int:
    """Number of instants offset + k*period (k >= 0) that are <= x."""
    if x < offset:
        return 0
    return (x - offset) // period + 1


def _intersect(a: tuple[int, int], b: tuple[int, int]) -> tuple[int, int] | None:
    """The instants common to {o1 + k*p1} and {o2 + k*p2} (k >= 0), as (first, period), or None.

    Chinese remainder theorem: t = o1 (mod p1) and t = o2 (mod p2) has solutions iff
    o1 = o2 (mod gcd); they repeat every lcm, and the first one >= max(o1, o2) is kept.
    """
    (o1, p1), (o2, p2) = a, b
    g = math.gcd(p1, p2)
    if (o2 - o1) % g:
        return None
    lcm = p1 // g * p2
    # t = o1 + p1 * k with p1 * k = o2 - o1 (mod p2): k = ((o2 - o1) / g) * inv(p1 / g) (mod p2 / g)
    m = p2 // g
    k = ((o2 - o1) // g * pow(p1 // g, -1, m)) % m if m > 1 else 0
    t = o1 + p1 * k
    lo = max(o1, o2)
    if t < lo:
        t += -(-(lo - t) // lcm) * lcm
    return t, lcm


def count_union(progressions: list[tuple[int, int]], x: int) -> int:
    """Number of distinct instants <= x in the union of the progressions (first, period),
    by inclusion-exclusion over their intersections: exact, and independent of x's size."""
    total = 0

    def walk(start: int, current: tuple[int, int], size: int) -> None:
        nonlocal total
        for j in range(start, len(progressions)):
            inter = progressions[j] if current is None else _intersect(current, progressions[j])
            if inter is None:
                continue
            n = _count_upto(x, *inter)
            if n == 0 and current is not None:
                continue  # every superset is empty below x too
            total += n if size % 2 == 0 else -n
            walk(j + 1, inter, size + 1)

    walk(0, None, 0)
    return total


class Plan:
    """The validated schedule of a scenario."""

    def __init__(self, scen):
        self.scen = scen
        self.modules = {m.name: m for m in scen.modules}
        self.order = {m.name: ROLE_ORDER.index(m.role) for m in scen.modules}
        self.links = {l.topic: l for l in scen.links}
        self.tick_ns = self._tick()
        self._check_links()
        self.outputs = {m: tuple(l.topic for l in scen.links if l.producer == m) for m in self.modules}
        self.inputs = {m: tuple(l.topic for l in scen.links if m in l.consumers) for m in self.modules}
        self.t_max_ns = scen.t_max_ns
        self._pattern_init()
        self._link_faults_init()

    # -- validation -------------------------------------------------------------------
    def _figures(self):
        for m in self.scen.modules:
            yield f"modules.{m.name}.period_s", m.period_ns
            yield f"modules.{m.name}.offset_s", m.offset_ns
        for l in self.scen.links:
            yield f"links.{l.topic}.period_s", l.period_ns
            yield f"links.{l.topic}.offset_s", l.offset_ns
            yield f"links.{l.topic}.latency_s", l.latency_ns

    def _tick(self) -> int:
        declared = self.scen.tick_ns
        if declared is not None:
            for path, v in self._figures():
                if v % declared:
                    raise ConfigError(
                        f"{path}: {v / 1e9:g} s is not a multiple of the base tick tick_s = {declared / 1e9:g} s"
                    )
            return declared
        g = 0
        for path, v in self._figures():
            if v == 0:
                continue
            g2 = math.gcd(g, v)
            if g2 < MIN_TICK_NS:
                raise ConfigError(
                    f"{path}: {v / 1e9:g} s brings the base tick (GCD of all periods, offsets and "
                    f"latencies) to {g2 / 1e9:g} s, below the {MIN_TICK_NS / 1e9:g} s minimum"
                )
            g = g2
        return g or MIN_TICK_NS

    def _check_links(self) -> None:
        for l in self.scen.links:
            p = self.modules[l.producer]
            if l.period_ns % p.period_ns:
                raise ConfigError(
                    f"links.{l.topic}.period_s: {l.period_ns / 1e9:g} s is not a multiple of the "
                    f"period of its producer {l.producer} ({p.period_ns / 1e9:g} s)"
                )
            if l.offset_ns < p.offset_ns or (l.offset_ns - p.offset_ns) % p.period_ns:
                raise ConfigError(
                    f"links.{l.topic}.offset_s: the link's instants are not instants of its producer {l.producer}"
                )

    # -- instants ---------------------------------------------------------------------
    def module_due(self, name: str, t: int) -> bool:
        m = self.modules[name]
        return t >= m.offset_ns and (t - m.offset_ns) % m.period_ns == 0

    def link_due(self, topic: str, t: int) -> bool:
        l = self.links[topic]
        return t >= l.offset_ns and (t - l.offset_ns) % l.period_ns == 0

    def due_count(self, topic: str, consumer: str, t: int) -> int:
        """Messages of ``topic`` that ``consumer`` must have received when it steps at t."""
        l = self.links[topic]
        limit = t - l.latency_ns
        if l.latency_ns == 0 and self.order[l.producer] >= self.order[consumer]:
            limit -= 1  # produced later in the same instant: seen at the next step
        n = _count_upto(limit, l.offset_ns, l.period_ns)
        d = self.delays.get(topic)
        return n if d is None else self._delayed_count(l, t, n, *d)

    # -- link faults (atlas_core.faults, unit link) -------------------------------------
    def _link_faults_init(self) -> None:
        """Per topic the delay ``(t0, t1 or None, d)`` [ns] and the index ranges ``[k0, k1)`` of
        the lost messages (k1 None: every later one), in production order from 0; the
        repeating pattern starts once every delayed message is delivered."""
        self.delays: dict[str, tuple[int, int | None, int]] = {}
        self.lost: dict[str, list[tuple[int, int | None]]] = {}
        self.link_faults: dict[str, list] = {}  # producer -> its links' faults (its host reports them)
        for f in getattr(self.scen, "faults", ()):
            if f.kind != "link":
                continue
            l = self.links[f.topic]
            self.link_faults.setdefault(l.producer, []).append(f)
            t0 = f.t_start_ns
            t1 = None if f.duration_ns is None else t0 + f.duration_ns
            k0 = _count_upto(t0 - 1, l.offset_ns, l.period_ns)  # the first message produced at or after t0
            if f.mode == "delayed":
                d = int(round(f.magnitude * 1e9))
                self.delays[f.topic] = (t0, t1, d)
                self._periodic_from_ns = max(self._periodic_from_ns, (t0 if t1 is None else t1) + l.latency_ns + d + 1)
            else:
                k1 = (
                    k0 + 1
                    if f.mode == "lost"
                    else (None if t1 is None else _count_upto(t1 - 1, l.offset_ns, l.period_ns))
                )
                self.lost.setdefault(f.topic, []).append((k0, k1))

    @staticmethod
    def _delayed_count(l, t: int, n: int, t0: int, t1: int | None, d: int) -> int:
        """The due count at t of a link whose messages produced in [t0, t1) are seen d later,
        the later ones not before them (the link keeps its order); ``n``: the count without
        the delay."""
        o, p, lat = l.offset_ns, l.period_ns, l.latency_ns
        n0 = _count_upto(t0 - 1, o, p)  # produced before the delay
        if n <= n0:
            return n
        n1 = None if t1 is None else _count_upto(t1 - 1, o, p)  # and up to its end
        if n1 is not None and n1 <= n0:
            return n
        seen = max(_count_upto(t - lat - d, o, p), n0)  # the delayed ones seen by t
        if n1 is None or seen < n1:
            return seen
        return max(n, n1)  # every delayed one seen: the later ones at their own latency

    def lost_for(self, consumer: str) -> dict[str, list[tuple[int, int | None]]]:
        """The lost message ranges of the consumer's inputs (its host drops them)."""
        return {tp: r for tp, r in self.lost.items() if tp in self.inputs[consumer]}

    def published_count(self, topic: str, t: int) -> int:
        """Messages of ``topic`` published up to and including instant t."""
        l = self.links[topic]
        return _count_upto(t, l.offset_ns, l.period_ns)

    def stops(self):
        """Every instant where some module is due, in order, up to t_max."""
        mods = list(self.modules.values())
        nxt = {m.name: m.offset_ns for m in mods}
        while True:
            t = min(nxt.values())
            if t > self.t_max_ns:
                return
            yield t
            for m in mods:
                if nxt[m.name] == t:
                    nxt[m.name] = t + m.period_ns

    def instant(self, t: int) -> list[ModuleStep]:
        """The modules due at t, in the in-instant order, with their due outputs and input counts.

        From the repeating pattern once t is past every offset and latency (``_pattern_init``):
        the instant one hyperperiod earlier holds the same modules and outputs, and every count
        one hyperperiod's worth of messages fewer."""
        if t < self._periodic_from_ns or self._hyper_ns is None:
            return self._instant_direct(t)
        phase = (t - self._periodic_from_ns) % self._hyper_ns
        hit = self._pattern.get(phase)
        if hit is None:
            steps = self._instant_direct(t)
            per = self._link_period
            self._pattern[phase] = (
                t,
                [(s.module, s.due_outputs, tuple((tp, c, per[tp]) for tp, c in s.input_counts)) for s in steps],
            )
            return steps
        t0, items = hit
        return [ModuleStep(name, outs, tuple((tp, c + (t - t0) // p) for tp, c, p in ins)) for name, outs, ins in items]

    def _pattern_init(self) -> None:
        """The hyperperiod (LCM of every module and link period) and the time from which every
        instant repeats with it: past every offset, and past every link's offset plus latency,
        where each due count grows by one per link period."""
        periods = [m.period_ns for m in self.modules.values()] + [l.period_ns for l in self.links.values()]
        H = 1
        for p in periods:
            H = H // math.gcd(H, p) * p
        start = max(
            [m.offset_ns for m in self.modules.values()]
            + [l.offset_ns + l.latency_ns + 1 for l in self.links.values()]
            + [0]
        )
        # a pattern of more stops than this is not worth keeping: every instant is computed
        small = H // max(min(periods, default=H), 1) <= 100_000 * len(self.modules)
        self._hyper_ns = H if periods and small else None
        self._periodic_from_ns = start
        self._link_period = {tp: l.period_ns for tp, l in self.links.items()}
        self._pattern: dict[int, tuple[int, list]] = {}

    def _instant_direct(self, t: int) -> list[ModuleStep]:
        """``instant`` computed from the definitions (every module, link and count at t)."""
        steps = []
        for name in sorted(self.modules, key=lambda n: self.order[n]):
            if not self.module_due(name, t):
                continue
            outs = frozenset(tp for tp in self.outputs[name] if self.link_due(tp, t))
            ins = tuple((tp, self.due_count(tp, name, t)) for tp in self.inputs[name])
            steps.append(ModuleStep(name, outs, ins))
        return steps

    def count_stops(self, upto_ns: int | None = None) -> int:
        """Number of stops (instants where some module is due) up to and including ``upto_ns``
        (default t_max), computed without enumerating them."""
        x = self.t_max_ns if upto_ns is None else min(upto_ns, self.t_max_ns)
        return count_union([(m.offset_ns, m.period_ns) for m in self.modules.values()], x)

    # -- description ------------------------------------------------------------------
    def stops_per_second(self) -> float:
        n = self.count_stops(10 * 1_000_000_000 - 1)
        horizon = min(10.0, self.t_max_ns / 1e9)
        return n / horizon if horizon > 0 else 0.0

    def describe(self) -> str:
        s = self.scen
        lines = [
            f"scenario {s.name}  seed {s.seed}  t_max {s.t_max_ns / 1e9:g} s  base tick {self.tick_ns / 1e9:g} s"
            f"{' (declared)' if s.tick_ns else ' (GCD)'}",
            "",
            "modules (in-instant order):",
        ]
        for m in sorted(self.modules.values(), key=lambda m: self.order[m.name]):
            cmd = " ".join(m.command) if m.command else f"atlas node {m.cls}"
            lines.append(
                f"  {m.name:<5} role {m.role:<4} period {m.period_ns / 1e9:g} s ({1e9 / m.period_ns:g} Hz)"
                f"  offset {m.offset_ns / 1e9:g} s  command: {cmd}"
            )
        lines += ["", "links:"]
        for l in s.links:
            cons = ", ".join(l.consumers) or "(recorded only)"
            lines.append(
                f"  {l.topic:<28} {l.type.split('/')[-1]:<18} {l.producer:>4} -> {cons:<8}"
                f" period {l.period_ns / 1e9:g} s ({1e9 / l.period_ns:g} Hz)  latency {l.latency_ns / 1e9:g} s"
            )
        n_stops = self.count_stops()
        lines += ["", f"stops per second: {self.stops_per_second():g}   stops up to t_max: {n_stops}"]
        return "\n".join(lines)
