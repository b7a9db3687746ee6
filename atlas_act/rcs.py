"""RCS thrusters: minimum impulse bit, valve delays, PWM and PAM modulation.

Purpose
    Turns the commanded on-time of each of the 24 thrusters for one actuator cycle into
    a piecewise-constant force/torque/mass-flow profile over that cycle.

Model
    - Quantisation: t_min = MIB / F_nom. Each thruster's request is its commanded
      on-time plus any carried remainder; a request below t_min fires nothing and is
      carried to the next cycle (``carry_subminimum``; else dropped), a request of at
      least t_min fires in full (up to the cycle length). Delivered and commanded
      on-time therefore never differ by more than t_min per thruster (cumulatively and
      per cycle), i.e. by one minimum impulse bit.
    - PWM: the command pulse of thruster i is [t, t + tau_i) (leading edge at the cycle
      start); the thrust is on from the command's rising edge + ``open_delay_s`` to its
      falling edge + ``close_delay_s`` (a pulse width change of close - open per pulse).
      Pulses held through a cycle boundary are one pulse (no new opening delay), and a
      tail that runs past the cycle end is delivered at the start of the next cycle.
      Equal edges are merged; each segment is constant.
    - PAM: the same pulse impulse as an equivalent average thrust over the cycle,
      F tau_eff / P, with tau_eff = tau + (close - open) for a new pulse (less the overlap
      with the previous pulse's tail that PWM would merge), capped at the cycle and the
      excess carried into the next cycle. Over a run PWM and PAM deliver the same
      impulse; PAM has no edges (one segment).
    - Thrust levels, directions and the mass flow F_i / (Isp g0) come in as the 7 x 24
      channel matrix [force(3); torque about the reference point(3); mass flow(1)].

Limitations
    Rectangular thrust (no valve or chamber transient); no thruster failures.
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel

NS = 1_000_000_000


@kernel
def rcs_quantise(on_time_s, carry, P, t_fire, keep, tau):
    """Delivered command on-times tau [ns] (int64, per thruster) from the commanded ones
    [s] and the carried remainders ``carry`` [ns] (updated in place); returns how many fire."""
    n_fired = 0
    for i in range(on_time_s.shape[0]):
        x = on_time_s[i]
        c = carry[i]
        tau[i] = 0
        if x == 0.0 and c == 0:
            continue
        req = int(round(x * NS)) + c
        if req >= t_fire:
            tv = req if req < P else P
            tau[i] = tv
            n_fired += 1
            carry[i] = req - tv if keep else 0  # the excess over the cycle, if any
        else:
            carry[i] = req if keep else 0  # a sub-minimum request
    return n_fired


@kernel
def pwm_fresh(tau, t0, P, do, dc, GT, order, rows, b_out, v_out, on_out, open_until):
    """PWM profile of a cycle with no tail and no held pulse from the last one.

    Every rise is at t0 + do; the segments end at the falls in time order (ties by
    thruster index), each closing one or more thrusters. Writes the boundaries b_out,
    the constant channel values v_out of each segment, the realised on-time on_out [s]
    and the fall times open_until [ns] (0: not fired); returns (number of boundaries,
    last fall [ns]). Scratch: ``order`` (n,) int64, ``rows`` (n + 1, channels).
    """
    n = tau.shape[0]
    m = GT.shape[1]
    t1 = t0 + P
    r = t0 + do
    base = t0 + dc
    k = 0
    for i in range(n):
        on_out[i] = 0.0
        open_until[i] = 0
        if tau[i] > 0:
            f = max(tau[i] + base, r)
            open_until[i] = f
            j = k  # insertion by (fall, index): i ascending keeps ties stable
            while j > 0 and open_until[order[j - 1]] > f:
                order[j] = order[j - 1]
                j -= 1
            order[j] = i
            k += 1
    # rows[j]: channels of the thrusters order[j:] (still open after j falls); rows[k] = 0
    for c in range(m):
        rows[k, c] = 0.0
    for j in range(k - 1, -1, -1):
        for c in range(m):
            rows[j, c] = rows[j + 1, c] + GT[order[j], c]
    b_out[0] = t0
    nb = 1
    if r > t0 and k > 0:
        for c in range(m):
            v_out[0, c] = 0.0
        b_out[1] = r
        nb = 2
    last = t0
    j_open = 0  # falls before the start of the current segment
    for j in range(k):
        i = order[j]
        f = open_until[i]
        last = f
        fc = f if f < t1 else t1
        on_out[i] = (fc - r) / NS
        if fc > b_out[nb - 1]:
            for c in range(m):
                v_out[nb - 1, c] = rows[j_open, c]
            b_out[nb] = fc
            nb += 1
        j_open = j + 1
    if t1 > b_out[nb - 1]:
        for c in range(m):
            v_out[nb - 1, c] = rows[j_open, c]
        b_out[nb] = t1
        nb += 1
    return nb, last


class Rcs:
    """The 24 thrusters over successive cycles.

    Parameters
    ----------
    p : atlas_act.params.RcsParams
    period_ns : int
        Actuator cycle [ns].
    G : ndarray, shape (7, n)
        Per thruster when on: force in B [N], torque about r_ref in B [N m], mass flow [kg/s].
    t_min_s : float
        Minimum on-time (MIB / nominal thrust) [s].
    """

    def __init__(self, p, period_ns: int, G: np.ndarray, t_min_s: float):
        self.p = p
        self.P = int(period_ns)
        self.G = np.asarray(G, dtype=float)
        self.GT = np.ascontiguousarray(self.G.T)
        self.GT_per_ns = self.GT / float(period_ns)  # PAM: average over the cycle per ns on
        self.n = self.G.shape[1]
        self.t_min_ns = int(round(t_min_s * NS))
        self.do = int(round(p.open_delay_s * NS))
        self.dc = int(round(p.close_delay_s * NS))
        self.pwm = p.modulation == "pwm"
        self.carry_on = p.carry_subminimum
        self.t_fire_ns = max(self.t_min_ns, 1)
        self.zero8 = np.zeros((1, self.G.shape[0]))
        self.reset()

    def reset(self) -> None:
        # the state, in place (the cycle kernel of atlas_act.cycle shares these arrays)
        self.state = np.zeros((5, self.n), dtype=np.int64)
        self.carry = self.state[0]  # sub-minimum remainder [ns]
        self.open_until = self.state[1]  # PWM: pending falling edge (abs ns)
        self.cont = self.state[2]  # 1: command held through the last cycle end
        self.spill_ns = self.state[3]  # PAM: impulse carried as on-time
        self.prev_tau = self.state[4]  # PAM: last cycle's command pulse
        self.flags = np.zeros(2, dtype=np.int64)  # [a tail runs into the coming cycle, any thruster held]
        # work buffers of the kernels
        m = self.G.shape[0]
        self._tau = np.zeros(self.n, dtype=np.int64)
        self._order = np.zeros(self.n, dtype=np.int64)
        self._rows = np.zeros((self.n + 1, m))
        self._b = np.zeros(self.n + 3, dtype=np.int64)
        self._v = np.zeros((self.n + 2, m))

    active = property(lambda s: bool(s.flags[0]), lambda s, v: s.flags.__setitem__(0, int(v)))
    cont_any = property(lambda s: bool(s.flags[1]), lambda s, v: s.flags.__setitem__(1, int(v)))

    def quantise(self, on_time_s) -> np.ndarray:
        """Delivered command on-times [ns] (int64 (n,), a work buffer) from the commanded ones [s]."""
        rcs_quantise(np.asarray(on_time_s, dtype=float), self.carry, self.P, self.t_fire_ns, self.carry_on, self._tau)
        return self._tau

    def step(self, t0_ns: int, on_time_s: np.ndarray):
        """Profile over [t0, t0 + P) for the commanded on-times (shape (n,), [s]).

        Returns
        -------
        (b, S, E) : profile with 8 channels (force, torque, main and RCS mass flow),
            constant segments (S is E)
        on_time_s : ndarray (n,), realised thrust-on time of each thruster in the cycle [s]
        """
        tau = self.quantise(on_time_s)
        t1 = t0_ns + self.P
        if self.pwm:
            if not self.active and not self.cont_any:
                return self._pwm_fresh(t0_ns, t1, tau)
            return self._pwm_general(t0_ns, t1, tau.copy())
        return self._pam(t0_ns, t1, tau.copy())

    def _pam(self, t0, t1, tau):
        if self.dc == self.do:
            # equal delays: every pulse delivers exactly its command within the cycle
            v = (tau @ self.GT_per_ns)[None, :]
            return (np.array([t0, t1], dtype=np.int64), v, v), tau / NS
        # width change of a new pulse, as PWM realises it: close - open, less the overlap
        # with the previous pulse's tail when the command gap is shorter than that
        delta = self.dc - self.do
        if delta > 0:
            gap = np.where(self.prev_tau > 0, self.P - self.prev_tau, delta)
            extra = np.minimum(gap, delta)
        else:
            extra = np.where(self.cont != 0, 0, delta)
        eff = tau + np.where(tau > 0, extra, 0) + self.spill_ns
        np.maximum(eff, 0, out=eff)
        deliver = np.minimum(eff, self.P)
        self.spill_ns[:] = eff - deliver
        self.prev_tau[:] = tau
        self.cont[:] = tau >= self.P
        v = (deliver / self.P) @ self.GT
        v = v[None, :]
        return (np.array([t0, t1], dtype=np.int64), v, v), deliver / NS

    def _pwm_fresh(self, t0, t1, tau):
        """No tail and no held pulse from the last cycle (kernel ``pwm_fresh``)."""
        on = np.empty(self.n)
        falls = np.empty(self.n, dtype=np.int64)
        nb, last = pwm_fresh(
            tau, t0, self.P, self.do, self.dc, self.GT, self._order, self._rows, self._b, self._v, on, falls
        )
        v = self._v[: nb - 1].copy()
        if last >= t0 + self.P + self.dc:  # some pulse held through the cycle end
            self.cont[:] = tau >= self.P
            self.cont_any = True
        if last > t1:  # a tail runs into the next cycle
            self.open_until[:] = falls
            self.active = True
        return (self._b[:nb].copy(), v, v), on

    def _pwm_general(self, t0, t1, tau):
        fire = tau > 0
        # tail of the previous pulse: [t0, se)
        se = np.minimum(np.maximum(self.open_until, t0), t1)
        # this cycle's pulse: [r2, f2_abs)
        r2 = np.where(self.cont != 0, t0, t0 + self.do)
        f2_abs = np.maximum(t0 + tau + self.dc, r2)
        r2 = np.where(fire, r2, t1)
        f2_abs = np.where(fire, f2_abs, t1)
        merge = fire & (se >= r2)
        r2 = np.where(merge, t0, r2)
        f2_abs = np.where(merge, np.maximum(se, f2_abs), f2_abs)
        se = np.where(merge, t0, se)
        r2 = np.minimum(r2, t1)
        f2 = np.minimum(f2_abs, t1)
        self.open_until[:] = np.where(fire, f2_abs, 0)
        self.cont[:] = tau >= self.P
        self.cont_any = bool(self.cont.any())
        self.active = bool((self.open_until > t1).any())
        edges = np.unique(np.concatenate(([t0, t1], se, r2, f2)))
        left = edges[:-1, None]
        mask = (left < se[None, :]) | ((left >= r2[None, :]) & (left < f2[None, :]))
        v = mask.astype(float) @ self.GT
        on_ns = (se - t0) + (f2 - r2)
        return (edges.astype(np.int64), v, v), on_ns / NS
