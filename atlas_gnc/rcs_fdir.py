"""RCS thruster FDIR: rate-residual detection, isolation by torque signature, reconfiguration.

Purpose
    The flight software's watch on its 24 RCS thrusters, from what it measures (the IMU
    angle and velocity increments) and what it commanded (the on-times of each actuator
    cycle). A pure model: ``RcsFdir.command`` takes each cycle's command, ``RcsFdir.imu``
    the IMU samples; ``RcsFdir.update`` returns the events of the cycles it closed. It never
    reads a clock, the truth or the scenario's faults.
Residual (per actuator cycle k of period T, ``command_lag_cycles`` after its command)
    The mean body rate over cycle k is w_k = sum(dtheta) / T (the IMU intervals tile the
    cycles). For thrust F of thruster i, on from delta to delta + t_i within its cycle
    (delta the valve opening delay), the momentum gained from the middle of cycle k to
    the middle of cycle k + 1 is b_i F c_i with
        c_i = t_i^k (delta + t_i^k / 2) / T + t_i^{k+1} (1 - (delta + t_i^{k+1} / 2) / T)   [s]
    (c = T for a thruster on all the time), b_i its torque column about the estimated centre
    of mass (as atlas_core.rcs_geometry.force_torque_matrix, the allocator's B, gives it; the kernel
    close_cycle forms it in its loop). The torque residual
        r_tau = [J (w_{k+1} - w_k) - sum_i b_i F c_i] / T + w x J w - tau_ME   [N m]
    with J the GNC's inertia estimate and tau_ME the main engines' offset torque (the
    negative of the thrust-vector control's feed-forward); the force residual of cycle k
    is r_F = m dv_k / T - F_ME - sum_i d_i F t_i^k / T [N]. A baseline takes out the slow
    part: b_k = a + c |F_ME| / F_REF per component, fitted by exponentially weighted least
    squares (forgetting time ``baseline_tau_s``; a running mean at first), because most of
    the slow part scales with the main engines' thrust (the centre-of-mass estimate's error
    delta makes a torque |F_ME| delta, the engines' thrust errors one of their offsets: about
    90 N m for 5 mm at full thrust, which a constant baseline could not follow through the
    approach's throttling); it is frozen while a CUSUM is high. The innovation e_k is the
    residual less the baseline.
Detection and isolation (one test: a bank of CUSUMs, Page 1954; Basseville and Nikiforov 1993)
    Each hypothesis h = (thruster j, stuck on | stuck off) has a signature per cycle: stuck
    on, j firing the whole cycle less what it was commanded (force d_j F (T - t_j) / T,
    torque b_j F (T - c_j) / T); stuck off, minus what it was commanded (-d_j F t_j / T,
    -b_j F c_j / T). With W the innovation scales (``sigma_*``: IMU noise, slosh and the
    engines' transients, from the nominal, divert and terminal runs), the log-likelihood
    ratio increment of h is
        l_hk = (W s_hk) . (W e_k) - (1/2 + m) |W s_hk|^2,   m = k (sigma_s + sqrt(2) sigma_m)
    where m takes off the share of the per-run thruster errors up to ``k_sigma`` (ACT's thrust
    scale and misalignment figures: an error of m |s| along s is never a fault). Each
    increment is clipped to +-``increment_max`` (so no single cycle decides: the persistence
    is ceil(cusum_threshold / increment_max) cycles at least) and g_h = max(0, g_h + l_hk).
    A g_h over ``cusum_threshold`` is a detection; the hypothesis of the largest unclipped
    CUSUM (the same sum without the clipping) is isolated, its thruster and mode; the latency
    reported is the time since the start of the cycle after g_h was last zero (the CUSUM's
    estimate of the onset).
    A stuck-on thruster and the stuck-off one opposite it (the loop fires it to counter)
    differ by the size: the opposite's signature follows its duty, not the full thrust. The
    force separates the thrusters whose torques are equal (a lower axial and the upper axial
    opposite: a pure-pitch pair). A main-engine switch (engines on or off) clears the CUSUMs
    and masks the test for ``inhibit_s``.
    An isolation must also explain the residual: the mean innovation of the last four cycles
    less the mean signature of the isolated hypothesis is within ``explained_max`` innovation
    scales on every axis; else the residual is not a thruster's (a main engine losing thrust
    makes a torque and an axial force no single thruster can: 20 % of an offset engine is
    about 700 N m and 1,200 N), an ``unexplained`` fdir event is reported and the test starts
    again.
Reconfiguration
    The failed thruster's column is removed from the allocation (RcsCommand.set_failed);
    a stuck-on thruster's force and torque are taken off the demand as a known disturbance,
    and from then on the residual's model has the thruster as it failed (on all the time,
    or never), so a second failure is still seen.
Assumptions
    PWM commands (a pulse at the start of the cycle); the IMU intervals tile the actuator
    cycles; rigid body. Limitations: a stuck-off thruster is found only once it has been
    commanded enough (a few minimum impulse bits); a leak is not a hypothesis (a large one
    looks stuck on); a fault of a main engine is not told apart from the RCS here (its
    signature fits no thruster's: no isolation, unless it looks like one).
References
    Page, Continuous inspection schemes, Biometrika 41 (1954); Basseville and Nikiforov,
    Detection of Abrupt Changes (1993), ch. 2 and 7; Isermann, Fault-Diagnosis Systems
    (2006), ch. 10.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel
from atlas_gnc.params import RcsFdirParams  # noqa: F401 (re-exported: the FDIR's parameters)

STUCK_ON, STUCK_OFF = "stuck_on", "stuck_off"
F_REF_N = 10_000.0  # the main engines' thrust scale of the baseline's regressor [N]
BASE_P0 = 1.0e6  # the baseline fit's initial covariance (no prior: a running mean at first)


N_RECENT = 4  # cycles of the explained-residual check


@kernel
def close_cycle(
    r_B, d_B, F, T, dl, failed, err_s, err_m, com, J, dth0, dth1, on0, on1, tau_me, F_me, mass, dv0, res, s_on, s_off
):
    """The residual res (6,) [F N, tau N m] of a cycle and its hypotheses' signatures
    (6, n) stuck on / off, from the cycle's and its successor's terms; returns
    (the reported threshold's error part [N m], |F_ME| [N]). Columns of ``failed`` thrusters
    are zero. ``tau_me`` is the mean of the two cycles' main-engine torques."""
    n = r_B.shape[0]
    w0 = np.empty(3)
    wd = np.empty(3)
    wm = np.empty(3)
    for a in range(3):
        w0[a] = dth0[a] / T
        wd[a] = dth1[a] / T - w0[a]
        wm[a] = 0.5 * (w0[a] + dth1[a] / T)
    # J (w1 - w0), w x J w
    Jd = np.zeros(3)
    Jw = np.zeros(3)
    for a in range(3):
        for b in range(3):
            Jd[a] += J[a, b] * wd[b]
            Jw[a] += J[a, b] * wm[b]
    tq = np.zeros(3)
    fc = np.zeros(3)
    err2 = 0.0
    for i in range(n):
        lx = r_B[i, 0] - com[0]
        ly = r_B[i, 1] - com[1]
        lz = r_B[i, 2] - com[2]
        dx, dy, dz = d_B[i, 0], d_B[i, 1], d_B[i, 2]
        bx = ly * dz - lz * dy
        by = lz * dx - lx * dz
        bz = lx * dy - ly * dx
        a_ = min(on0[i], T - dl)
        b_ = min(on1[i], T - dl)
        cw = a_ * (dl + 0.5 * a_) / T + b_ * (1.0 - (dl + 0.5 * b_) / T)
        tq[0] += bx * F * cw
        tq[1] += by * F * cw
        tq[2] += bz * F * cw
        fo = F * on0[i] / T
        fc[0] += dx * fo
        fc[1] += dy * fo
        fc[2] += dz * fo
        lever = math.sqrt(lx * lx + ly * ly + lz * lz)
        bn = math.sqrt(bx * bx + by * by + bz * bz)
        e = (err_s * bn + err_m * lever) * F * cw / T
        err2 += e * e
        if failed[i]:
            for a in range(6):
                s_on[a, i] = 0.0
                s_off[a, i] = 0.0
        else:
            son = F * (T - on0[i]) / T
            soff = F * on0[i] / T
            ton = F * (T - cw) / T
            toff = F * cw / T
            s_on[0, i] = dx * son
            s_on[1, i] = dy * son
            s_on[2, i] = dz * son
            s_on[3, i] = bx * ton
            s_on[4, i] = by * ton
            s_on[5, i] = bz * ton
            s_off[0, i] = -dx * soff
            s_off[1, i] = -dy * soff
            s_off[2, i] = -dz * soff
            s_off[3, i] = -bx * toff
            s_off[4, i] = -by * toff
            s_off[5, i] = -bz * toff
    res[3] = (Jd[0] - tq[0]) / T + (wm[1] * Jw[2] - wm[2] * Jw[1]) - tau_me[0]
    res[4] = (Jd[1] - tq[1]) / T + (wm[2] * Jw[0] - wm[0] * Jw[2]) - tau_me[1]
    res[5] = (Jd[2] - tq[2]) / T + (wm[0] * Jw[1] - wm[1] * Jw[0]) - tau_me[2]
    for a in range(3):
        res[a] = mass * dv0[a] / T - F_me[a] - fc[a]
    return math.sqrt(err2), math.sqrt(F_me[0] * F_me[0] + F_me[1] * F_me[1] + F_me[2] * F_me[2])


@kernel
def cusum_update(e, w, s_on, s_off, half_margin, inc_max, k, failed, g, G, since):
    """One cycle of the CUSUM bank on the innovation e (6,): g (clipped increments) and G
    (unclipped) of each hypothesis (2, n), the cycle after each g last was zero; the largest g."""
    n = g.shape[1]
    z = np.empty(6)
    for a in range(6):
        z[a] = e[a] * w[a]
    gmax = 0.0
    for m in range(2):
        S = s_on if m == 0 else s_off
        for j in range(n):
            if failed[j]:
                g[m, j] = 0.0
                G[m, j] = 0.0
                continue
            zq = 0.0
            qq = 0.0
            for a in range(6):
                q = S[a, j] * w[a]
                zq += z[a] * q
                qq += q * q
            inc = zq - half_margin * qq
            Gj = G[m, j] + inc
            G[m, j] = Gj if Gj > 0.0 else 0.0
            inc = min(max(inc, -inc_max), inc_max)
            gj = g[m, j] + inc
            if gj <= 0.0:
                gj = 0.0
                since[m, j] = k + 1
            g[m, j] = gj
            if gj > gmax:
                gmax = gj
    return gmax


@kernel
def baseline_fit(lam, p_max, phi, r, theta, P):
    """One step of the baseline's exponentially weighted least squares: theta (2, 6), P (2, 2)."""
    p0 = P[0, 0] * phi[0] + P[0, 1] * phi[1]
    p1 = P[1, 0] * phi[0] + P[1, 1] * phi[1]
    den = lam + phi[0] * p0 + phi[1] * p1
    k0 = p0 / den
    k1 = p1 / den
    for a in range(6):
        inn = r[a] - (phi[0] * theta[0, a] + phi[1] * theta[1, a])
        theta[0, a] += k0 * inn
        theta[1, a] += k1 * inn
    a00 = (P[0, 0] - k0 * p0) / lam
    a01 = (P[0, 1] - k0 * p1) / lam
    a10 = (P[1, 0] - k1 * p0) / lam
    a11 = (P[1, 1] - k1 * p1) / lam
    tr = a00 + a11
    if tr > p_max:
        f = p_max / tr
        a00 *= f
        a01 *= f
        a10 *= f
        a11 *= f
    P[0, 0] = a00
    P[1, 1] = a11
    P[0, 1] = P[1, 0] = 0.5 * (a01 + a10)


class _Cycle:
    """What is known of one actuator cycle: the command flown, the model terms, the IMU sums."""

    __slots__ = ("k", "on", "tau_me", "F_me", "mass", "com", "J", "engines", "dth", "dv", "covered")

    def __init__(self, k: int, n: int):
        self.k = k
        self.on = np.zeros(n)
        self.tau_me = np.zeros(3)
        self.F_me = np.zeros(3)
        self.mass = 0.0
        self.com = np.zeros(3)
        self.J = np.eye(3)
        self.engines = ()
        self.dth = np.zeros(3)
        self.dv = np.zeros(3)
        self.covered = 0.0


class RcsFdir:
    """Parameters: ``cfg`` (RcsFdirParams), RCS geometry (r_B_m, d_B) (n, 3) each, thrust [N],
    actuator cycle [s]."""

    def __init__(self, cfg: RcsFdirParams, rcs_r_B_m, rcs_d_B, thrust_N: float, cycle_s: float):
        self.cfg = cfg
        self.r = np.asarray(rcs_r_B_m, dtype=float)
        self.d = np.asarray(rcs_d_B, dtype=float)
        self.n = self.r.shape[0]
        self.F = float(thrust_N)
        self.T = float(cycle_s)
        self.T_ns = int(round(cycle_s * 1e9))
        sm = math.radians(cfg.misalignment_sigma_deg)
        self._err_s, self._err_m = cfg.k_sigma * cfg.thrust_scale_sigma, cfg.k_sigma * math.sqrt(2.0) * sm
        self._margin = self._err_s + self._err_m
        self.w = 1.0 / np.array([cfg.sigma_force_axial_N] + [cfg.sigma_force_N] * 2 + [cfg.sigma_torque_Nm] * 3)
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.cycles: dict[int, _Cycle] = {}
        self.failed: dict[int, str] = {}  # thruster -> mode, isolated
        self.failed_mask = np.zeros(n, dtype=np.bool_)
        # the baseline's least-squares fit: coefficients (2, 6) of [1, |F_ME| / F_REF] for
        # [F (3) N, tau (3) N m], and their information's inverse (2, 2)
        self.theta = np.zeros((2, 6))
        self.P = np.eye(2) * BASE_P0
        self.n_base = 0
        self.g = np.zeros((2, n))  # CUSUM of each hypothesis: (stuck on, stuck off) x thruster
        self.G = np.zeros((2, n))  # the same without the clipping (which ranks them)
        self.since = np.zeros((2, n), dtype=np.int64)  # cycle after each CUSUM last was zero
        # the last N_RECENT cycles' innovations and hypotheses' signatures (a ring)
        self.recent_e = np.zeros((N_RECENT, 6))
        self.recent_s = np.zeros((N_RECENT, 2, 6, n))
        self.n_recent = 0
        self.inhibit_until_ns = -1
        self._engines = None
        self.last = None  # (t_s, innovation (6,), threshold) of the last closed cycle
        self._res = np.zeros(6)
        self._tau = np.zeros(3)
        self._phi = np.zeros(2)

    # ------------------------------------------------------------------ inputs
    def _cycle(self, k: int) -> _Cycle:
        c = self.cycles.get(k)
        if c is None:
            c = self.cycles[k] = _Cycle(k, self.n)
        return c

    def command(self, t_ns: int, on_time_s, tau_me_B, F_me_B, mass_kg, com_B, J_B, engines) -> None:
        """The command issued at t_ns (a cycle start): on-times (n,) [s], the main engines'
        torque about the CoM [N m] and force [N] in B, the mass properties, the engines on."""
        k = t_ns // self.T_ns + self.cfg.command_lag_cycles
        c = self._cycle(k)
        c.on[:] = on_time_s
        for j, mode in self.failed.items():
            c.on[j] = self.T if mode == STUCK_ON else 0.0
        c.tau_me[:] = tau_me_B
        c.F_me[:] = F_me_B
        c.mass = float(mass_kg)
        c.com[:] = com_B
        c.J = np.array(J_B, dtype=float)
        eng = tuple(bool(e) for e in engines)
        c.engines = eng
        if eng != self._engines:  # the first command too: the engines start
            self.inhibit_until_ns = t_ns + int(self.cfg.inhibit_s * 1e9)
        self._engines = eng

    def imu(self, samples) -> None:
        """IMU samples (atlas_gnc.samples.ImuSample): their increments summed per cycle."""
        for s in samples:
            mid = s.t_ns - int(s.dt_s * 0.5e9)
            c = self._cycle(mid // self.T_ns)
            c.dth += s.dtheta_B_rad
            c.dv += s.dv_B_mps
            c.covered += s.dt_s

    # ------------------------------------------------------------------ step
    def update(self, t_ns: int) -> tuple[list, list]:
        """Close every cycle whose IMU data and successor are complete; returns the events
        (t_ns, kind, detail) and the failures isolated: list of (j, mode)."""
        events, found = [], []
        if not self.cfg.enabled:
            self.cycles.clear()
            return events, found
        for k in sorted(self.cycles):
            c0, c1 = self.cycles.get(k), self.cycles.get(k + 1)
            if c1 is None or c0.mass <= 0.0 or c1.mass <= 0.0:
                continue
            if c0.covered < self.T - 1e-6 or c1.covered < self.T - 1e-6:
                continue
            del self.cycles[k]
            self._test(t_ns, k, c0, c1, events, found)
        # drop stale cycles (a gap in the IMU data)
        for k in list(self.cycles):
            if (k + 4) * self.T_ns < t_ns:
                del self.cycles[k]
        return events, found

    def _test(self, t_ns: int, k: int, c0: _Cycle, c1: _Cycle, events: list, found: list) -> None:
        """The test of cycle k (c0, its successor c1), closed at the step t_ns: the residual
        (kernel close_cycle), the innovation, the CUSUM bank (cusum_update), the baseline fit
        (baseline_fit) and, over the threshold, the decision."""
        cfg = self.cfg
        slot = self.n_recent % N_RECENT
        S = self.recent_s[slot]
        tau = self._tau
        np.add(c0.tau_me, c1.tau_me, out=tau)
        tau *= 0.5
        r = self._res
        err, fme = close_cycle(
            self.r,
            self.d,
            self.F,
            self.T,
            cfg.valve_delay_s,
            self.failed_mask,
            self._err_s,
            self._err_m,
            c0.com,
            c0.J,
            c0.dth,
            c1.dth,
            c0.on,
            c1.on,
            tau,
            c0.F_me,
            c0.mass,
            c0.dv,
            r,
            S[0],
            S[1],
        )
        thr = cfg.floor_torque_Nm + err
        phi = self._phi
        phi[0], phi[1] = 1.0, fme / F_REF_N
        e = self.recent_e[slot]
        if self.n_base > 0:
            np.subtract(r, phi @ self.theta, out=e)
        else:
            e[:] = 0.0
        self.n_recent += 1
        self.last = (t_ns * 1e-9, e.copy(), thr)
        if t_ns < self.inhibit_until_ns:
            self._restart(k)
            return
        gmax = cusum_update(
            e,
            self.w,
            S[0],
            S[1],
            0.5 + self._margin,
            cfg.increment_max,
            k,
            self.failed_mask,
            self.g,
            self.G,
            self.since,
        )
        if gmax < 0.5 * cfg.cusum_threshold:
            baseline_fit(1.0 - self.T / cfg.baseline_tau_s, 2.0 * BASE_P0, phi, r, self.theta, self.P)
            self.n_base += 1
        if gmax < cfg.cusum_threshold:
            return
        # the decision on the clipped sums, the thruster by the full ones
        m, j = (int(x) for x in np.unravel_index(int(np.argmax(self.G)), self.G.shape))
        mode = STUCK_ON if m == 0 else STUCK_OFF
        others = np.delete(self.G, j, axis=1)
        nr = min(self.n_recent, N_RECENT)
        res = self.recent_e[:nr].mean(axis=0)
        sig = self.recent_s[:nr, m, :, j].mean(axis=0)
        left = float(np.max(np.abs((res - sig) * self.w)))
        if left > cfg.explained_max:
            # no thruster of the hypothesis explains the residual (a main engine's thrust
            # change, a mass or inertia error): no isolation, the test starts again
            events.append(
                (
                    t_ns,
                    "fdir",
                    {
                        "unit": "rcs",
                        "action": "unexplained",
                        "t_s": round(t_ns * 1e-9, 9),
                        "best": f"rcs.{j} {mode}",
                        "residual_torque_Nm": [round(float(x), 3) for x in res[3:]],
                        "residual_force_N": [round(float(x), 3) for x in res[:3]],
                        "left_sigma": round(left, 3),
                    },
                )
            )
            self._restart(k)
            return
        detail = {
            "unit": f"rcs.{j}",
            "action": "isolated",
            "mode": mode,
            "t_s": round(t_ns * 1e-9, 9),
            "residual_torque_Nm": [round(float(x), 3) for x in res[3:]],
            "residual_force_N": [round(float(x), 3) for x in res[:3]],
            "threshold_Nm": round(float(thr), 3),
            "cusum": round(float(self.G[m, j]), 3),
            "cusum_next_unit": round(float(others.max()) if others.size else 0.0, 3),
            "latency_s": round(t_ns * 1e-9 - float(self.since[m, j]) * self.T, 6),
        }
        events.append((t_ns, "fdir", detail))
        found.append((j, mode))
        self.failed[j] = mode
        self.failed_mask[j] = True
        self._restart(k)

    def _restart(self, k: int) -> None:
        """Every CUSUM back to zero, from the cycle after k."""
        self.g[:] = 0.0
        self.G[:] = 0.0
        self.since[:] = k + 1
