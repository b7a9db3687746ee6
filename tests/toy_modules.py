"""Small real modules for framework tests: a body falling under lunar gravity onto flat
ground, an altimeter, a descent-rate controller and a throttled engine.

They use the standard topics and messages, so the scheduler, lockstep, recorder and both
run modes are exercised exactly as with the full models. Vertical axis only: x_B = up.
"""

from __future__ import annotations

import json

import numpy as np
from atlas_msgs.msg import ActuatorProfile, Altimeter, Event, MainEngineCommand, TruthState

from atlas_core.module import Module, StepResult
from atlas_io.msgutil import header, stamp_ns
from atlas_core.seeding import stream

G_MOON = 1.62


class ToyDke(Module):
    role = "dke"

    def __init__(self, params, ctx):
        super().__init__(params, ctx)
        self.h = float(params.get("h0_m", 100.0))
        self.v = float(params.get("v0_mps", 0.0))
        self.m = float(params.get("mass_kg", 1000.0))
        self.t_prev = None
        self.segs = []  # (t0, t1, f0, f1)
        self.fail_at_s = params.get("fail_at_s")

    def _force(self, t):
        for t0, t1, f0, f1 in self.segs:
            if t0 <= t < t1:
                return f0 + (f1 - f0) * (t - t0) / (t1 - t0)
        return 0.0

    def step(self, t_ns, inbox, due):
        if self.fail_at_s is not None and t_ns / 1e9 >= self.fail_at_s:
            raise RuntimeError("injected failure")
        for p in inbox.get("/atlas/act/profile", []):
            ts = [x / 1e9 for x in p.t_ns]
            for k in range(len(ts) - 1):
                self.segs.append((ts[k], ts[k + 1], p.force_start_b_n[3 * k], p.force_end_b_n[3 * k]))
        t = t_ns / 1e9
        events, terminate, outcome = [], False, ""
        if self.t_prev is not None:
            n = 8
            dt = (t - self.t_prev) / n
            for i in range(n):
                ti = self.t_prev + i * dt
                a = self._force(ti + 0.5 * dt) / self.m - G_MOON
                h_new = self.h + self.v * dt + 0.5 * a * dt * dt
                if h_new <= 0.0:
                    # root of h + v s + a s^2 / 2 = 0 inside the sub-step
                    disc = max(self.v * self.v - 2.0 * a * self.h, 0.0)
                    s = (-self.v - np.sqrt(disc)) / a if abs(a) > 1e-12 else -self.h / self.v
                    if not (0.0 <= s <= dt):
                        s = (-self.v + np.sqrt(disc)) / a
                    self.v += a * s
                    self.h = 0.0
                    t_ev = ti + s
                    outcome = "landed" if abs(self.v) <= 1.5 else "crashed"
                    detail = {
                        "t_s": t_ev,
                        "v_vertical_mps": abs(self.v),
                        "v_horizontal_mps": 0.0,
                        "tilt_deg": 0.0,
                        "rate_dps": 0.0,
                        "r_BL_L_m": [0.0, 0.0, 0.0],
                        "outcome": outcome,
                    }
                    ev_ns = int(round(t_ev * 1e9))
                    events.append(
                        Event(
                            header=header(ev_ns),
                            source=self.ctx.name,
                            kind="touchdown",
                            detail_json=json.dumps(detail, sort_keys=True),
                        )
                    )
                    terminate = True
                    break
                self.h, self.v = h_new, self.v + a * dt
        self.t_prev = t
        self.segs = [s for s in self.segs if s[1] > t]
        out = {}
        if "/atlas/dke/truth" in due:
            out["/atlas/dke/truth"] = TruthState(
                header=header(t_ns, "L"),
                r_bl_l_m=[0.0, 0.0, self.h],
                v_bl_l_mps=[0.0, 0.0, self.v],
                q_lb=[0.7071067811865476, 0.0, -0.7071067811865476, 0.0],
                q_ib=[1.0, 0.0, 0.0, 0.0],
                altitude_m=self.h,
                mass_kg=self.m,
                propellant_kg=[0.0],
            )
        return StepResult(messages=out, events=events, terminate=terminate, outcome=outcome)


class ToySen(Module):
    role = "sen"

    def __init__(self, params, ctx):
        super().__init__(params, ctx)
        self.rng = stream(ctx.seed, ctx.name, "altimeter")
        self.sigma = float(params.get("sigma_m", 0.05))
        self.h = None

    def step(self, t_ns, inbox, due):
        for m in inbox.get("/atlas/dke/truth", []):
            self.h = m.altitude_m
        out = {}
        if "/atlas/sen/radar_altimeter" in due:
            valid = self.h is not None
            rng = (self.h + self.sigma * self.rng.standard_normal()) if valid else 0.0
            out["/atlas/sen/radar_altimeter"] = Altimeter(
                header=header(t_ns),
                kind=Altimeter.RADAR,
                valid=valid,
                range_m=float(rng),
                sigma_m=self.sigma,
                boresight_b=[-1.0, 0.0, 0.0],
            )
        return StepResult(messages=out)


class ToyVis(Module):
    """A module of the optional vision role: publishes invalid crater fixes (it finds none)."""

    role = "vis"

    def step(self, t_ns, inbox, due):
        from atlas_msgs.msg import CraterBearings

        return StepResult(messages={tp: CraterBearings(header=header(t_ns), valid=False) for tp in due})


class ToyGnc(Module):
    role = "gnc"

    def __init__(self, params, ctx):
        super().__init__(params, ctx)
        self.m = float(params.get("mass_kg", 1000.0))
        self.f_max = float(params.get("thrust_max_N", 3000.0))
        self.hist = []
        self.nan_at_s = params.get("nan_at_s")

    def step(self, t_ns, inbox, due):
        for a in inbox.get("/atlas/sen/radar_altimeter", []):
            if a.valid:
                self.hist.append((stamp_ns(a.header) / 1e9, a.range_m))
        self.hist = self.hist[-6:]
        out = {}
        if "/atlas/gnc/me_cmd" in due:
            thr = 0.0
            if len(self.hist) >= 2:
                (t0, h0), (t1, h1) = self.hist[0], self.hist[-1]
                v = (h1 - h0) / (t1 - t0) if t1 > t0 else 0.0
                v_ref = -max(1.0, 0.1 * h1)
                thr = np.clip(self.m * (G_MOON + 1.5 * (v_ref - v)) / self.f_max, 0.0, 1.0)
            if self.nan_at_s is not None and t_ns / 1e9 >= self.nan_at_s:
                thr = float("nan")
            out["/atlas/gnc/me_cmd"] = MainEngineCommand(
                header=header(t_ns), on=[True, False, False], throttle=[float(thr), 0.0, 0.0]
            )
        return StepResult(messages=out)


class ToyAct(Module):
    role = "act"

    def __init__(self, params, ctx):
        super().__init__(params, ctx)
        self.f_max = float(params.get("thrust_max_N", 3000.0))
        self.thr = 0.0

    def step(self, t_ns, inbox, due):
        events = []
        for c in inbox.get("/atlas/gnc/me_cmd", []):
            if np.isfinite(c.throttle[0]) and 0.0 <= c.throttle[0] <= 1.0:
                self.thr = float(c.throttle[0])
            else:
                events.append(
                    Event(
                        header=header(t_ns),
                        source=self.ctx.name,
                        kind="fault",
                        detail_json=json.dumps({"reason": "invalid throttle, holding"}),
                    )
                )
        f = self.thr * self.f_max
        t1 = t_ns + self.ctx.period_ns
        out = {
            "/atlas/act/profile": ActuatorProfile(
                header=header(t_ns),
                t_ns=[t_ns, t1],
                force_start_b_n=[f, 0.0, 0.0],
                force_end_b_n=[f, 0.0, 0.0],
                torque_start_b_nm=[0.0] * 3,
                torque_end_b_nm=[0.0] * 3,
                n_tanks=1,
                mdot_start_kgps=[0.0],
                mdot_end_kgps=[0.0],
            )
        }
        return StepResult(messages={k: v for k, v in out.items() if k in due}, events=events)
