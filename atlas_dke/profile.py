"""Actuator profile timeline: the piecewise-linear forces, torques and mass flows from ACT.

Purpose
    Keep the segments received so far and answer, for a time interval, the segment
    boundaries inside it and the linear forcing on each piece.
Assumptions
    A profile covers [t_ns[0], t_ns[-1]); a newer profile supersedes the older ones from its
    first boundary on (everything at or after it is dropped). Times not covered: zero force,
    zero torque, zero mass flow. Forces/torques in B; torques about ``r_ref_B_m``.
Limitations
    None known; segments are kept until they end before the propagated time.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Segment:
    """One linear piece on [t0_ns, t1_ns): value(t) = start + (end - start) (t - t0)/(t1 - t0)."""

    t0_ns: int
    t1_ns: int
    f0: tuple   # force at t0, B [N]
    f1: tuple
    tq0: tuple  # torque about r_ref at t0, B [N m]
    tq1: tuple
    md0: tuple  # mass flow per tank at t0 [kg/s]
    md1: tuple
    r_ref: tuple  # reference point in B [m]
    md_slope: tuple = ()   # (md1 - md0) / duration [kg/s^2]
    f_slope: tuple = ()    # (f1 - f0) / duration [N/s]
    tq_slope: tuple = ()   # (tq1 - tq0) / duration [N m/s]


ZERO3 = (0.0, 0.0, 0.0)


class ProfileTimeline:
    """Segments received so far, oldest first, non-overlapping."""

    def __init__(self, n_tanks: int = 5):
        self.n_tanks = n_tanks
        self.segments: list[Segment] = []

    def add(self, t_ns, force_start, force_end, torque_start, torque_end, r_ref, n_tanks,
            mdot_start, mdot_end):
        """Add one ActuatorProfile's content (plain sequences). Supersedes what follows t_ns[0]."""
        t_ns = [int(t) for t in t_ns]
        n = len(t_ns) - 1
        if n <= 0:
            return
        nt = int(n_tanks)
        if nt != self.n_tanks:
            raise ValueError(f"profile n_tanks {nt} != vehicle tanks {self.n_tanks}")
        t_first = t_ns[0]
        segs = self.segments
        while segs and segs[-1].t0_ns >= t_first:
            segs.pop()
        if segs and segs[-1].t1_ns > t_first:
            s = segs.pop()
            segs.append(_truncate(s, t_first))
        rr = tuple(float(a) for a in r_ref)
        fs, fe = _floats(force_start), _floats(force_end)
        ts, te = _floats(torque_start), _floats(torque_end)
        ms, me = _floats(mdot_start), _floats(mdot_end)
        for k in range(n):
            a, b = t_ns[k], t_ns[k + 1]
            if b <= a:
                continue
            i, j = 3 * k, nt * k
            md0, md1 = tuple(ms[j:j + nt]), tuple(me[j:j + nt])
            d = (b - a) * 1e-9
            f0, f1 = tuple(fs[i:i + 3]), tuple(fe[i:i + 3])
            t0, t1 = tuple(ts[i:i + 3]), tuple(te[i:i + 3])
            segs.append(Segment(a, b, f0, f1, t0, t1, md0, md1, rr,
                                tuple((q1 - q0) / d for q0, q1 in zip(md0, md1)),
                                ((f1[0] - f0[0]) / d, (f1[1] - f0[1]) / d, (f1[2] - f0[2]) / d),
                                ((t1[0] - t0[0]) / d, (t1[1] - t0[1]) / d, (t1[2] - t0[2]) / d)))

    def prune(self, t_ns: int):
        """Forget segments that end at or before t_ns."""
        segs = self.segments
        i = 0
        while i < len(segs) and segs[i].t1_ns <= t_ns:
            i += 1
        if i:
            del segs[:i]

    def pieces(self, t0_ns: int, t1_ns: int):
        """Split [t0, t1] at every segment boundary: list of (a_ns, b_ns, segment or None)."""
        out = []
        t = t0_ns
        for s in self.segments:
            if s.t1_ns <= t:
                continue
            if s.t0_ns >= t1_ns:
                break
            if s.t0_ns > t:
                out.append((t, s.t0_ns, None))
                t = s.t0_ns
            b = min(s.t1_ns, t1_ns)
            out.append((t, b, s))
            t = b
            if t >= t1_ns:
                break
        if t < t1_ns:
            out.append((t, t1_ns, None))
        return out


def _floats(seq) -> list:
    """A message array field (numpy array, array.array or list) as a list of Python floats."""
    tl = getattr(seq, "tolist", None)
    return [float(v) for v in (tl() if tl is not None else seq)]


def _truncate(s: Segment, t_end: int) -> Segment:
    f = (t_end - s.t0_ns) / (s.t1_ns - s.t0_ns)

    def lerp(a, b):
        return tuple(x + f * (y - x) for x, y in zip(a, b))

    return Segment(s.t0_ns, t_end, s.f0, lerp(s.f0, s.f1), s.tq0, lerp(s.tq0, s.tq1),
                   s.md0, lerp(s.md0, s.md1), s.r_ref, s.md_slope, s.f_slope, s.tq_slope)
