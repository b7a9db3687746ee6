"""Main-engine thrust: on/off delays, build-up and tail-off, throttle limits, errors.

Purpose
    Turns the per-engine on/off and throttle commands into the realised thrust of each
    engine over one actuator cycle, as piecewise-linear pieces whose impulse equals the
    analytic transient exactly.

Model (per engine, thrust as a fraction y of the full thrust F_max)
    - An on-command takes effect ``on_delay_s`` later (ignition); an off-command
      ``off_delay_s`` later (shutdown). A contrary command before that cancels it.
    - While on, the throttle reference u follows the commanded throttle (clipped to
      [throttle_min, throttle_max] by validation upstream) at no more than
      ``throttle_rate_max_ps``; at ignition u jumps to the commanded throttle (the rate
      limit acts on throttling, not on the start-up transient).
    - Realisation errors act on the steady state: the thrust target is
      u_real = (1 + k) u + b / F_max, with the scale-factor error k and the bias b drawn
      per run; the direction is misaligned by small angles (atlas_act.errors).
    - The thrust follows its target with a first-order lag: tau_on (``buildup_tau_s``)
      while on, tau_off (``tailoff_tau_s``) after shutdown, towards 0. Tail-off ends
      (thrust set to 0, engine state off) when y falls below ``tailoff_cutoff_frac``.
    - With a target u_real(s) = A + B s over a sub-interval (constant or ramping), the
      exact solution is y(s) = (A - B tau) + B s + C exp(-s / tau),
      C = y(0) - A + B tau, and its integral is closed-form.

Linear pieces
    Each sub-interval is split where the exponential term is large, into pieces of
    length min(tau, tau sqrt(6 tol / |C exp(-s/tau)|)) (tol = ``shape_tol_N`` / F_max). A piece
    starts at the exact value and its end value is chosen so that its integral is the
    exact integral; the pieces then deviate from the analytic curve by less than about
    tol (h^2 / (6 tau^2) of the exponential amplitude) and the impulse is exact to
    rounding.

Limitations
    No combustion roughness, no thrust-chamber pressure dynamics beyond the first-order
    lag, no gimbal. Times of events are rounded to the ns.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core.jit import kernel

NS = 1_000_000_000

OFF, STARTING, ON, STOPPING, TAILOFF = 0, 1, 2, 3, 4
PHASE_NAMES = ("off", "starting", "on", "stopping", "tailoff")


# engine state layout: integer part (phase, event time [ns]) and float part (y, u, target)
I_PHASE, I_T_EVENT = 0, 1
F_Y, F_U, F_TARGET = 0, 1, 2


@kernel
def command_engine(ei, ef, i, t_ns, on, throttle, on_delay_ns, off_delay_ns):
    """Apply a (valid) command at t_ns to engine i of the state arrays ``ei`` (n, 2) int64
    [phase, event time ns] and ``ef`` (n, 3) [y, u, target]. Level-triggered: repeating it
    changes nothing."""
    ph = ei[i, I_PHASE]
    if on:
        ef[i, F_TARGET] = throttle
        if ph == OFF or ph == TAILOFF:
            ei[i, I_PHASE] = STARTING
            ei[i, I_T_EVENT] = t_ns + on_delay_ns
        elif ph == STOPPING:
            ei[i, I_PHASE] = ON
    else:
        if ph == ON:
            ei[i, I_PHASE] = STOPPING
            ei[i, I_T_EVENT] = t_ns + off_delay_ns
        elif ph == STARTING:
            ei[i, I_PHASE] = TAILOFF if ef[i, F_Y] > 0.0 else OFF


class Engine:
    """One main engine: state machine plus analytic first-order thrust response.

    Parameters
    ----------
    p : atlas_act.params.MainEngineParams
    thrust_max_N : float
        Full thrust [N] (scaled by the realisation errors for the truth).
    scale_err : float
        Scale-factor error k [-].
    bias_N : float
        Thrust bias [N] (acts while on).
    state : (ei, ef, i), optional
        Row i of the engines' state arrays (``command_engine``), shared with the cycle
        kernel of atlas_act.cycle; own arrays if not given.
    """

    def __init__(self, p, thrust_max_N: float, scale_err: float = 0.0, bias_N: float = 0.0, state=None):
        self.p = p
        self.F_max = float(thrust_max_N)
        self.gain = 1.0 + float(scale_err)
        self.bias_frac = float(bias_N) / self.F_max
        self.tau_on = p.buildup_tau_s
        self.tau_off = p.tailoff_tau_s
        self.rate = p.throttle_rate_max_ps
        self.tol = p.shape_tol_N / self.F_max
        self.cut = p.tailoff_cutoff_frac
        self.on_delay_ns = int(round(p.on_delay_s * NS))
        self.off_delay_ns = int(round(p.off_delay_s * NS))
        if state is None:
            state = (np.zeros((1, 2), dtype=np.int64), np.zeros((1, 3)), 0)
        self._ei, self._ef, self._i = state
        self.reset()

    # the state, as views on the shared arrays
    phase = property(lambda s: int(s._ei[s._i, I_PHASE]), lambda s, v: s._ei.__setitem__((s._i, I_PHASE), v))
    t_event_ns = property(lambda s: int(s._ei[s._i, I_T_EVENT]), lambda s, v: s._ei.__setitem__((s._i, I_T_EVENT), v))
    y = property(lambda s: float(s._ef[s._i, F_Y]), lambda s, v: s._ef.__setitem__((s._i, F_Y), v))
    u = property(lambda s: float(s._ef[s._i, F_U]), lambda s, v: s._ef.__setitem__((s._i, F_U), v))
    target = property(lambda s: float(s._ef[s._i, F_TARGET]), lambda s, v: s._ef.__setitem__((s._i, F_TARGET), v))

    def reset(self) -> None:
        self.phase = OFF
        self.y = 0.0  # thrust fraction at the current time
        self.u = 0.0  # rate-limited throttle reference
        self.target = 0.0  # commanded throttle
        self.t_event_ns = 0  # ignition or shutdown time (STARTING / STOPPING)

    @property
    def is_on(self) -> bool:
        """True from the ignition command to the end of the tail-off."""
        return self.phase != OFF

    def command(self, t_ns: int, on: bool, throttle: float) -> None:
        """Apply a (valid) command at t_ns. Level-triggered: repeating it changes nothing."""
        command_engine(
            self._ei, self._ef, self._i, int(t_ns), bool(on), float(throttle), self.on_delay_ns, self.off_delay_ns
        )

    def flameout(self) -> None:
        """Propellant gone: thrust stops at once."""
        self.phase = OFF
        self.y = 0.0
        self.u = 0.0

    # ------------------------------------------------------------------ propagation
    def advance(self, t0_ns: int, t1_ns: int):
        """Propagate over [t0, t1) and return its pieces.

        Returns
        -------
        b : list[int], n+1 boundaries [ns]
        ys, ye : list[float], n start/end thrust fractions of each linear piece
        """
        b = [t0_ns]
        ys: list[float] = []
        ye: list[float] = []
        c = t0_ns
        while c < t1_ns:
            ph = self.phase
            if ph == OFF:
                self._flat(b, ys, ye, t1_ns, 0.0)
                c = t1_ns
                continue
            if ph == STARTING or ph == TAILOFF:
                nxt = t1_ns
                if ph == STARTING and self.t_event_ns < nxt:
                    nxt = max(self.t_event_ns, c)
                if self.y > 0.0:
                    s_cut = self.tau_off * math.log(self.y / self.cut) if self.y > self.cut else 0.0
                    t_cut = c + int(math.ceil(s_cut * NS))
                    hit_cut = t_cut <= nxt
                    end = min(nxt, t_cut)
                    if end > c:
                        self._lag(b, ys, ye, c, end, 0.0, 0.0, self.tau_off)
                    if hit_cut:
                        self.y = 0.0
                        if ph == TAILOFF:
                            self.phase = OFF
                    c = end
                else:
                    if nxt > c:
                        self._flat(b, ys, ye, nxt, 0.0)
                    c = nxt
                if self.phase == STARTING and c >= self.t_event_ns:
                    self.phase = ON
                    self.u = self.target
                continue
            # ON or STOPPING: ramp the reference towards the target, lag tau_on
            nxt = t1_ns
            if ph == STOPPING and self.t_event_ns < nxt:
                nxt = max(self.t_event_ns, c)
            du = self.target - self.u
            if du != 0.0:
                rate = math.copysign(self.rate, du)
                t_r = c + int(math.ceil(abs(du) / self.rate * NS))
                end = min(nxt, t_r)
            else:
                rate = 0.0
                t_r = None
                end = nxt
            if end > c:
                A = self.gain * self.u + self.bias_frac
                B = self.gain * rate
                self._lag(b, ys, ye, c, end, A, B, self.tau_on)
                if t_r is not None and end >= t_r:
                    self.u = self.target
                else:
                    self.u += rate * (end - c) / NS
            elif t_r is not None and end >= t_r:
                self.u = self.target
            c = end
            if self.phase == STOPPING and c >= self.t_event_ns:
                self.phase = TAILOFF
        return b, ys, ye

    def _flat(self, b, ys, ye, t_end, v):
        if ys and ys[-1] == v and ye[-1] == v:
            b[-1] = t_end  # extend the previous flat piece
        else:
            b.append(t_end)
            ys.append(v)
            ye.append(v)

    def _lag(self, b, ys, ye, c, end, A, B, tau):
        """Exact first-order response to the target A + B s over [c, end), as pieces."""
        lin0 = A - B * tau
        C = self.y - lin0
        h_tot = (end - c) / NS
        if abs(C) < 1e-13:
            # already on the particular solution: exactly linear
            y_end = lin0 + B * h_tot
            if B == 0.0:
                self._flat(b, ys, ye, end, lin0)
            else:
                b.append(end)
                ys.append(self.y)
                ye.append(y_end)
            self.y = y_end
            return
        s = 0.0
        k = c
        tol = self.tol
        while k < end:
            amp = abs(C) * math.exp(-s / tau)
            if amp > tol:
                # rounded down to a power of sqrt(2) ms: engines with slightly different
                # amplitudes then get the same boundaries (fewer merged segments)
                hp = tau * math.sqrt(6.0 * tol / amp)
                hp = 0.001 * 2.0 ** (math.floor(2.0 * math.log2(max(hp, 0.001) / 0.001)) / 2.0)
            else:
                hp = h_tot
            if lin0 + B * s < 2.0 * amp:
                # the decaying term dominates (tail-off): pieces no longer than tau keep
                # the exact-integral end value non-negative
                hp = min(hp, tau)
            k2 = min(end, k + max(int(hp * NS), 1_000_000))  # pieces of at least 1 ms
            s2 = (k2 - c) / NS
            h = s2 - s
            e1 = math.exp(-s / tau)
            e2 = math.exp(-s2 / tau)
            y1 = lin0 + B * s + C * e1
            integ = lin0 * h + 0.5 * B * (s2 * s2 - s * s) + C * tau * (e1 - e2)
            b.append(k2)
            ys.append(y1)
            ye.append(max(2.0 * integ / h - y1, 0.0))
            k, s = k2, s2
        y_end = lin0 + B * s + C * math.exp(-s / tau)
        if B == 0.0 and abs(y_end - lin0) < 1e-13:
            y_end = lin0
        self.y = y_end


MAX_PIECES = 1024  # bound of the pieces of one cycle (pieces are >= 1 ms; a few ramp ends more)


@kernel
def _piece_length_s(amp, tau, tol, h_tot):
    """Length [s] of the next linear piece of an exponential term of amplitude ``amp``:
    tau sqrt(6 tol / amp), rounded down to a power of sqrt(2) ms (engines with slightly
    different amplitudes then get the same boundaries), or the rest ``h_tot`` once the
    term is below tol."""
    if amp > tol:
        hp = tau * math.sqrt(6.0 * tol / amp)
        return 0.001 * 2.0 ** (math.floor(2.0 * math.log2(max(hp, 0.001) / 0.001)) / 2.0)
    return h_tot


@kernel
def advance_alike(gains, biases, y, uv, tau, tol, rate_max, t0_ns, t1_ns, b_out, ys_out, ye_out):
    """Propagate engines that share their state machine (on, same throttle reference uv[0]
    and target uv[1]) over [t0, t1) on common pieces (the kernel of ``advance_group``).

    gains, biases: (n,) 1 + k_i and b_i / F_max; y: (n,) thrust fractions, updated in place;
    uv: [u, target], u updated in place. Writes the boundaries b_out[0..m] [ns] and the
    start/end fractions ys_out[k, i], ye_out[k, i] of the m pieces; returns m.
    """
    n_e = y.shape[0]
    lin0 = np.empty(n_e)
    Bv = np.empty(n_e)
    C = np.empty(n_e)
    u = uv[0]
    target = uv[1]
    b_out[0] = t0_ns
    m = 0
    c = t0_ns
    while c < t1_ns:
        du = target - u
        ramp_done = False
        if du != 0.0:
            rate = math.copysign(rate_max, du)
            t_r = c + int(math.ceil(abs(du) / rate_max * NS))
            end = min(t1_ns, t_r)
            ramp_done = end >= t_r
        else:
            rate = 0.0
            end = t1_ns
        amp0 = 0.0
        for i in range(n_e):
            Bv[i] = gains[i] * rate
            lin0[i] = gains[i] * u + biases[i] - Bv[i] * tau
            x = y[i] - lin0[i]
            C[i] = x if abs(x) >= 1e-13 else 0.0
            amp0 = max(amp0, abs(C[i]))
        h_tot = (end - c) / NS
        if amp0 == 0.0:
            m += 1
            b_out[m] = end
            for i in range(n_e):
                ys_out[m - 1, i] = y[i]
                y[i] = lin0[i] + Bv[i] * h_tot
                ye_out[m - 1, i] = y[i]
        else:
            s = 0.0
            k = c
            while k < end:
                hp = _piece_length_s(amp0 * math.exp(-s / tau), tau, tol, h_tot)
                k2 = min(end, k + max(int(hp * NS), 1_000_000))
                s2 = (k2 - c) / NS
                h = s2 - s
                e1 = math.exp(-s / tau)
                e2 = math.exp(-s2 / tau)
                q = 0.5 * (s2 * s2 - s * s)
                w = tau * (e1 - e2)
                m += 1
                b_out[m] = k2
                for i in range(n_e):
                    y1 = lin0[i] + Bv[i] * s + C[i] * e1
                    ys_out[m - 1, i] = y1
                    ye_out[m - 1, i] = max(2.0 * (lin0[i] * h + Bv[i] * q + C[i] * w) / h - y1, 0.0)
                k, s = k2, s2
            e_end = math.exp(-s / tau)
            for i in range(n_e):
                yy = lin0[i] + Bv[i] * s + C[i] * e_end
                if rate == 0.0 and abs(yy - lin0[i]) < 1e-13:
                    yy = lin0[i]
                y[i] = yy
        if ramp_done:
            u = target
        else:
            u += rate * (end - c) / NS
        c = end
    uv[0] = u
    return m


def advance_group(engines, t0_ns: int, t1_ns: int, work=None):
    """Propagate engines that share their state machine over [t0, t1) on common pieces.

    Applies when every engine is on (or stopping after t1), with the same throttle
    reference and target, i.e. the engines were commanded alike (the usual case); they
    differ only in their realisation errors and thrust. The exponential basis and the
    piece boundaries are computed once (from the largest amplitude), each engine's
    values are linear combinations of it: the same exact integrals as ``Engine.advance``.
    The propagation is the kernel ``advance_alike``; ``work`` = (b, ys, ye) buffers
    (MAX_PIECES + 1,), (MAX_PIECES, n), (MAX_PIECES, n), allocated if not given.

    Returns
    -------
    None if the engines do not share their state, else
    b : int64 array, m+1 boundaries [ns]
    ys, ye : arrays (m, n), start/end thrust fractions of each engine (views of ``work``)
    """
    e0 = engines[0]
    ph = e0.phase
    if ph != ON and not (ph == STOPPING and e0.t_event_ns >= t1_ns):
        return None
    for e in engines[1:]:
        if e.phase != ph or e.u != e0.u or e.target != e0.target or e.t_event_ns != e0.t_event_ns:
            return None
        if e.tau_on != e0.tau_on or e.rate != e0.rate:  # an engine with a slow response
            return None
    n = len(engines)
    if work is None:
        work = (np.empty(MAX_PIECES + 1, dtype=np.int64), np.empty((MAX_PIECES, n)), np.empty((MAX_PIECES, n)))
    b, ys, ye = work
    gains = np.array([e.gain for e in engines])
    biases = np.array([e.bias_frac for e in engines])
    y = np.array([e.y for e in engines])
    uv = np.array([e0.u, e0.target])
    m = advance_alike(gains, biases, y, uv, e0.tau_on, e0.tol, e0.rate, t0_ns, t1_ns, b, ys, ye)
    for e, yy in zip(engines, y.tolist()):
        e.y = yy
        e.u = float(uv[0])
    return b[: m + 1], ys[:m, :n], ye[:m, :n]
