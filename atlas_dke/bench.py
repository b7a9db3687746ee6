"""Benchmark of the DKE module: cost of one integration step and of a 900 s run.

``bench()`` measures, with the full model (GRGM1200A degree 8, four slosh modes, mass
properties, gravity-gradient torque), the wall time of
- one DKE integration step without profile edges (one RK4 step, mass properties recomputed,
  truth built), in microseconds;
- one DKE step of the model alone (propagate + truth) under the PWM-like profile;
- a 900 s open-loop run through the adapter (profiles in, TruthState/ImuIdeal out) at
  8 Hz and at 16 Hz.
Each figure is given as wall time and as CPU time of this process (``*_cpu``), the latter
being robust to other work on the machine. The thrust profile is representative of ACT's PWM output: three engines at 6 kN with a
first-order throttle change every 10 s, and every 0.25 s cycle three to six RCS pulses of
10-120 ms starting at the cycle start (7 to 13 segments per cycle). Used by ``./atlas bench``.
"""

from __future__ import annotations

import time

import numpy as np

CYCLE_NS = 250_000_000


class _Both:
    """Wall and CPU time at once; arithmetic gives (wall, cpu) pairs."""

    def __init__(self, w=None, c=None):
        self.w = time.perf_counter() if w is None else w
        self.c = time.process_time() if c is None else c

    def __sub__(self, o):
        return _Both(self.w - o.w, self.c - o.c)

    def __truediv__(self, k):
        return _Both(self.w / k, self.c / k)

    def __mul__(self, k):
        return _Both(self.w * k, self.c * k)


_clock = _Both


def _cpu_too(fn, *args):
    """(wall, cpu) of fn(*args); the CPU figure is robust to other processes on the machine."""
    r = fn(*args)
    return r.w, r.c


def representative_profile(k: int, rng: np.random.Generator, mass_kg: float = 9900.0):
    """Arguments of DkeModel.add_profile for ACT cycle k (a PWM-like profile)."""
    t0 = k * CYCLE_NS
    thr = 1.0 if (k // 40) % 2 == 0 else 0.8
    thr_prev = 1.0 if ((k - 1) // 40) % 2 == 0 else 0.8
    T_end = 18000.0 * thr
    T_start = 18000.0 * thr_prev
    n = int(rng.integers(3, 7))
    on = np.sort(rng.uniform(0.010, 0.120, n))
    sign = rng.choice([-1.0, 1.0], size=(n, 2))
    edges = sorted(set([0] + [int(round(t * 1e9)) for t in on] + [CYCLE_NS]))
    edges = [e for i, e in enumerate(edges) if i == 0 or e > edges[i - 1]]
    nseg = len(edges) - 1
    f0, f1, t0_, t1_, m0, m1 = [], [], [], [], [], []
    for s in range(nseg):
        a, b = edges[s], edges[s + 1]

        def main(t):
            # first-order-like throttle change over the first 50 ms, linear pieces
            w = min(t / 50e6, 1.0)
            return T_start + (T_end - T_start) * w

        active = [i for i in range(n) if on[i] * 1e9 > a]
        fy = sum(220.0 * sign[i, 0] for i in active)
        fz = sum(220.0 * sign[i, 1] for i in active)
        tq = (0.0, -2.0 * fz, 2.0 * fy)
        f0 += [main(a), fy, fz]
        f1 += [main(b), fy, fz]
        t0_ += list(tq)
        t1_ += list(tq)
        md_main = main(a) / (320.0 * 9.80665) / 4
        md_main1 = main(b) / (320.0 * 9.80665) / 4
        md_rcs = len(active) * 220.0 / (220.0 * 9.80665)
        m0 += [md_main] * 4 + [md_rcs]
        m1 += [md_main1] * 4 + [md_rcs]
    return ([t0 + e for e in edges], f0, f1, t0_, t1_, [0.0, 0.0, 0.0], 5, m0, m1)


def profile_message(a, cls=None):
    """The ActuatorProfile message (lean, or of class ``cls``) that carries the
    DkeModel.add_profile arguments ``a``."""
    if cls is None:
        from atlas_io.messages import ActuatorProfile as cls

    return cls(
        t_ns=a[0],
        force_start_b_n=a[1],
        force_end_b_n=a[2],
        torque_start_b_nm=a[3],
        torque_end_b_nm=a[4],
        r_ref_b_m=a[5],
        n_tanks=a[6],
        mdot_start_kgps=a[7],
        mdot_end_kgps=a[8],
    )


def _model_step_us(period_ns: int, n: int = 1200) -> float:
    from atlas_dke.model import DkeModel
    from atlas_dke.params import Params
    from atlas_core.config import build

    p = build(Params, {"integrator": {"max_step_s": period_ns * 1e-9}}, "bench")
    m = DkeModel(p, site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})
    rng = np.random.default_rng(1)
    profiles = [representative_profile(k, rng) for k in range(n * period_ns // CYCLE_NS + 1)]
    t_start = _clock()
    for i in range(1, n + 1):
        t = i * period_ns
        if (t - period_ns) % CYCLE_NS == 0:
            m.add_profile(*profiles[(t - period_ns) // CYCLE_NS])
        m.propagate(t)
        m.truth()
    return (_clock() - t_start) / n * 1e6


def _integration_step_us(n: int = 2000) -> float:
    """One DKE step with the full model under a one-segment (edge-free) thrust profile:
    one RK4 step (4 right-hand sides), mass properties recomputed every step, truth built."""
    from atlas_dke.model import DkeModel
    from atlas_dke.params import Params
    from atlas_core.config import build

    p = build(Params, {"mass_update_kg": 0.0}, "bench")
    m = DkeModel(p, site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})
    md = [18000.0 / (320.0 * 9.80665) / 4] * 4 + [0.0]
    t_start = _clock()
    for i in range(1, n + 1):
        t = i * 125_000_000
        if i % 2 == 1:
            a = t - 125_000_000
            m.add_profile(
                [a, a + CYCLE_NS], [18000.0, 0, 0], [18000.0, 0, 0], [0.0] * 3, [0.0] * 3, [0.0] * 3, 5, md, md
            )
        m.propagate(t)
        m.truth()
    return (_clock() - t_start) / n * 1e6


def _run_s(period_ns: int, t_end_s: float = 900.0) -> float:
    from atlas_msgs.msg import ActuatorProfile
    from atlas_core.module import RunContext
    from atlas_core.interfaces import T_IMU_IDEAL, T_PROFILE, T_TRUTH
    from atlas_dke.module import DkeModule

    ctx = RunContext(
        name="dke",
        seed=1,
        period_ns=period_ns,
        offset_ns=0,
        output_period_ns={T_TRUTH: period_ns, T_IMU_IDEAL: period_ns},
        site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0},
    )
    mod = DkeModule({"integrator": {"max_step_s": period_ns * 1e-9}}, ctx)
    rng = np.random.default_rng(1)
    n_cycles = int(t_end_s * 1e9) // CYCLE_NS
    profiles = []
    for k in range(n_cycles):
        profiles.append(profile_message(representative_profile(k, rng), ActuatorProfile))
    due = frozenset({T_TRUTH, T_IMU_IDEAL})
    n = int(t_end_s * 1e9) // period_ns
    t_start = _clock()
    for i in range(n + 1):
        t = i * period_ns
        inbox = {}
        # the profile stamped t_a arrives at DKE's first step after t_a
        if i > 0 and ((t - period_ns) % CYCLE_NS == 0):
            inbox[T_PROFILE] = [profiles[(t - period_ns) // CYCLE_NS]]
        res = mod.step(t, inbox, due)
        if res.terminate:
            break
    return _clock() - t_start


def bench() -> dict:
    """Figures of the DKE module (see the module docstring)."""
    out = {}

    def put(name, fig, nd):
        out[name] = round(fig[0], nd)
        out[name + "_cpu"] = round(fig[1], nd)

    put("dke_integration_step_us", _cpu_too(_integration_step_us), 1)
    put("dke_step_us_8hz", _cpu_too(_model_step_us, 125_000_000), 1)
    put("dke_900s_8hz_s", _cpu_too(_run_s, 125_000_000), 3)
    put("dke_900s_16hz_s", _cpu_too(_run_s, 62_500_000), 3)
    return out


if __name__ == "__main__":
    print(bench())
