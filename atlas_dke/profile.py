"""Actuator profile timeline: the piecewise-linear forces, torques and mass flows from ACT.

Purpose
    Keep the segments received so far and answer, for a time interval, the segment
    boundaries inside it and the linear forcing on each piece.
Assumptions
    A profile covers [t_ns[0], t_ns[-1]); a newer profile supersedes the older ones from its
    first boundary on (everything at or after it is dropped). Times not covered: zero force,
    zero torque, zero mass flow. Forces/torques in B; torques about ``r_ref_B_m``.
Layout
    Segments are rows of two preallocated arrays, oldest first: ``seg_t`` (int64, t0_ns, t1_ns)
    and ``seg_v`` (float64): S_T0 t0 [s], S_F0/S_F1 force at t0/t1 (3), S_TQ0/S_TQ1 torque (3),
    S_FS/S_TQS their slopes per second (3), S_RR the torque reference point (3), then per tank
    S_MD0 mass flow at t0, S_MD1 at t1, S_MDS its slope (n_tanks each). Adding, pruning and
    splitting an interval into pieces are kernels; the DKE propagation kernel reads the rows.
Limitations
    None known; segments are kept until they end before the propagated time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from atlas_core.jit import kernel

S_T0, S_F0, S_F1, S_TQ0, S_TQ1, S_FS, S_TQS, S_RR, S_MD0 = 0, 1, 4, 7, 10, 13, 16, 19, 22


def n_cols(n_tanks: int) -> int:
    """Columns of ``seg_v`` for n_tanks tanks."""
    return S_MD0 + 3 * n_tanks


@dataclass(frozen=True)
class Segment:
    """One linear piece on [t0_ns, t1_ns): value(t) = start + (end - start) (t - t0)/(t1 - t0) (a row, as tuples)."""

    t0_ns: int
    t1_ns: int
    f0: tuple  # force at t0, B [N]
    f1: tuple
    tq0: tuple  # torque about r_ref at t0, B [N m]
    tq1: tuple
    md0: tuple  # mass flow per tank at t0 [kg/s]
    md1: tuple
    r_ref: tuple  # reference point in B [m]
    md_slope: tuple = ()  # (md1 - md0) / duration [kg/s^2]
    f_slope: tuple = ()  # (f1 - f0) / duration [N/s]
    tq_slope: tuple = ()  # (tq1 - tq0) / duration [N m/s]


@kernel
def add_to(seg_t, seg_v, n, t_ns, fs, fe, ts, te, rr, ms, me, nt):
    """Add one profile to the n rows held; returns the new row count.

    A newer profile supersedes what follows its first time: later rows are dropped, a row
    that overlaps it is truncated (keeping its ramp). Zero-length segments are skipped.
    """
    k_seg = t_ns.shape[0] - 1
    if k_seg <= 0:
        return n
    t_first = t_ns[0]
    while n > 0 and seg_t[n - 1, 0] >= t_first:
        n -= 1
    if n > 0 and seg_t[n - 1, 1] > t_first:
        r = n - 1
        f = (t_first - seg_t[r, 0]) / (seg_t[r, 1] - seg_t[r, 0])
        for j in range(3):
            seg_v[r, S_F1 + j] = seg_v[r, S_F0 + j] + f * (seg_v[r, S_F1 + j] - seg_v[r, S_F0 + j])
            seg_v[r, S_TQ1 + j] = seg_v[r, S_TQ0 + j] + f * (seg_v[r, S_TQ1 + j] - seg_v[r, S_TQ0 + j])
        for j in range(nt):
            a0, a1 = S_MD0 + j, S_MD0 + nt + j
            seg_v[r, a1] = seg_v[r, a0] + f * (seg_v[r, a1] - seg_v[r, a0])
        seg_t[r, 1] = t_first
    for k in range(k_seg):
        a, b = t_ns[k], t_ns[k + 1]
        if b <= a:
            continue
        d = (b - a) * 1e-9
        seg_t[n, 0], seg_t[n, 1] = a, b
        seg_v[n, S_T0] = a * 1e-9
        for j in range(3):
            f0, f1, q0, q1 = fs[3 * k + j], fe[3 * k + j], ts[3 * k + j], te[3 * k + j]
            seg_v[n, S_F0 + j], seg_v[n, S_F1 + j], seg_v[n, S_FS + j] = f0, f1, (f1 - f0) / d
            seg_v[n, S_TQ0 + j], seg_v[n, S_TQ1 + j], seg_v[n, S_TQS + j] = q0, q1, (q1 - q0) / d
            seg_v[n, S_RR + j] = rr[j]
        for j in range(nt):
            m0, m1 = ms[nt * k + j], me[nt * k + j]
            seg_v[n, S_MD0 + j], seg_v[n, S_MD0 + nt + j], seg_v[n, S_MD0 + 2 * nt + j] = m0, m1, (m1 - m0) / d
        n += 1
    return n


@kernel
def prune_to(seg_t, seg_v, n, t_ns):
    """Forget the rows that end at or before t_ns; returns the new row count."""
    i = 0
    while i < n and seg_t[i, 1] <= t_ns:
        i += 1
    if i == 0:
        return n
    for r in range(i, n):
        seg_t[r - i, 0], seg_t[r - i, 1] = seg_t[r, 0], seg_t[r, 1]
        for j in range(seg_v.shape[1]):
            seg_v[r - i, j] = seg_v[r, j]
    return n - i


@kernel
def pieces_to(seg_t, n, t0_ns, t1_ns, out):
    """Split [t0, t1] at every segment boundary into out rows (a_ns, b_ns, row or -1); returns the count."""
    c = 0
    t = t0_ns
    for i in range(n):
        s0, s1 = seg_t[i, 0], seg_t[i, 1]
        if s1 <= t:
            continue
        if s0 >= t1_ns:
            break
        if s0 > t:
            out[c, 0], out[c, 1], out[c, 2] = t, s0, -1
            c += 1
            t = s0
        b = min(s1, t1_ns)
        out[c, 0], out[c, 1], out[c, 2] = t, b, i
        c += 1
        t = b
        if t >= t1_ns:
            break
    if t < t1_ns:
        out[c, 0], out[c, 1], out[c, 2] = t, t1_ns, -1
        c += 1
    return c


def _i64(seq) -> np.ndarray:
    return np.ascontiguousarray(seq, dtype=np.int64)


def _f64(seq) -> np.ndarray:
    return np.ascontiguousarray(seq, dtype=np.float64)


class ProfileTimeline:
    """Segments received so far, oldest first, non-overlapping, in preallocated rows."""

    def __init__(self, n_tanks: int = 5, capacity: int = 256, count: np.ndarray | None = None):
        self.n_tanks = n_tanks
        self.seg_t = np.zeros((capacity, 2), dtype=np.int64)
        self.seg_v = np.zeros((capacity, n_cols(n_tanks)))
        # the row count lives in an int64 cell (``count``: a view given by the owner, whose step kernel updates it)
        self.count = np.zeros(1, dtype=np.int64) if count is None else count
        self.count[0] = 0
        self.piece_buf = np.zeros((2 * capacity + 1, 3), dtype=np.int64)

    @property
    def n(self) -> int:
        """Rows held."""
        return int(self.count[0])

    @n.setter
    def n(self, value: int):
        self.count[0] = value

    @property
    def capacity(self) -> int:
        """Rows the arrays hold before they grow."""
        return self.seg_t.shape[0]

    def reserve(self, k_seg: int) -> bool:
        """Make room for k_seg more rows; True if the arrays were replaced."""
        if self.n + k_seg <= self.seg_t.shape[0]:
            return False
        self._grow(self.n + k_seg)
        return True

    def add(self, t_ns, force_start, force_end, torque_start, torque_end, r_ref, n_tanks, mdot_start, mdot_end):
        """Add one ActuatorProfile's content (sequences). Supersedes what follows t_ns[0]."""
        nt = int(n_tanks)
        if nt != self.n_tanks:
            raise ValueError(f"profile n_tanks {nt} != vehicle tanks {self.n_tanks}")
        t = _i64(t_ns)
        self.reserve(t.shape[0])
        self.n = add_to(
            self.seg_t,
            self.seg_v,
            self.n,
            t,
            _f64(force_start),
            _f64(force_end),
            _f64(torque_start),
            _f64(torque_end),
            _f64(r_ref),
            _f64(mdot_start),
            _f64(mdot_end),
            nt,
        )

    def _grow(self, need: int):
        cap = max(need, 2 * self.seg_t.shape[0])
        seg_t, seg_v = np.zeros((cap, 2), dtype=np.int64), np.zeros((cap, self.seg_v.shape[1]))
        seg_t[: self.n], seg_v[: self.n] = self.seg_t[: self.n], self.seg_v[: self.n]
        self.seg_t, self.seg_v = seg_t, seg_v
        self.piece_buf = np.zeros((2 * cap + 1, 3), dtype=np.int64)

    def prune(self, t_ns: int):
        """Forget segments that end at or before t_ns."""
        self.n = prune_to(self.seg_t, self.seg_v, self.n, int(t_ns))

    def segment(self, i: int) -> Segment:
        """Row i as a Segment."""
        v = self.seg_v[i].tolist()
        nt = self.n_tanks
        md = S_MD0
        return Segment(
            int(self.seg_t[i, 0]),
            int(self.seg_t[i, 1]),
            tuple(v[S_F0 : S_F0 + 3]),
            tuple(v[S_F1 : S_F1 + 3]),
            tuple(v[S_TQ0 : S_TQ0 + 3]),
            tuple(v[S_TQ1 : S_TQ1 + 3]),
            tuple(v[md : md + nt]),
            tuple(v[md + nt : md + 2 * nt]),
            tuple(v[S_RR : S_RR + 3]),
            tuple(v[md + 2 * nt : md + 3 * nt]),
            tuple(v[S_FS : S_FS + 3]),
            tuple(v[S_TQS : S_TQS + 3]),
        )

    @property
    def segments(self) -> list[Segment]:
        """The rows held, as Segments."""
        return [self.segment(i) for i in range(self.n)]

    def piece_rows(self, t0_ns: int, t1_ns: int) -> np.ndarray:
        """Split [t0, t1] at every segment boundary: int64 rows (a_ns, b_ns, row or -1) (a view)."""
        c = pieces_to(self.seg_t, self.n, int(t0_ns), int(t1_ns), self.piece_buf)
        return self.piece_buf[:c]

    def pieces(self, t0_ns: int, t1_ns: int):
        """Split [t0, t1] at every segment boundary: list of (a_ns, b_ns, Segment or None)."""
        return [
            (int(a), int(b), self.segment(int(i)) if i >= 0 else None)
            for a, b, i in self.piece_rows(t0_ns, t1_ns).tolist()
        ]
