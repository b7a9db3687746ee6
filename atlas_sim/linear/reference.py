"""The reference trajectory: a composed run whose instants the linearization freezes.

Purpose
    Fly the scenario once (composed, with its seed) and keep, through the runtime's
    monitor hook, what each linearization point needs: the DKE model's state arena at
    that instant, the main-engine thrust, the GNC phase. The points are chosen after the
    flight: by default the middle of each phase and the first instant after every gain
    switch (phase change), or the phases and times asked for.
Limitations
    DKE arenas are kept once a second of sim time and at every phase change; a requested
    time is frozen at the nearest kept instant.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

import numpy as np

from atlas_core.interfaces import T_ACT_TEL, T_TEL
from atlas_dke.model import DkeModel
from atlas_sim.linear.plant import OperatingPoint

KEEP_EVERY_NS = 1_000_000_000


@dataclasses.dataclass
class Reference:
    samples: dict  # t_ns -> (DKE arena copy, thrust N, phase, engines)
    switches: list  # (t_ns, from phase, to phase)
    phases: list  # (phase, t0_ns, t1_ns)
    dke_factory: object  # () -> a new DkeModel of the scenario (its arena is replaced per point)
    scenario: object
    summary: dict


def fly(scen, out_dir: str | None = None) -> Reference:
    """Fly ``scen`` composed and keep the linearization samples."""
    from atlas_sim.modes.composed import run_composed

    state = {"thrust": 0.0, "phase": "", "engines": 0, "dke": None, "last_keep": None, "pending": None}
    samples: dict[int, tuple] = {}
    switches: list[tuple] = []
    timeline: list[tuple[int, str]] = []

    def monitor(rec):
        role = getattr(rec.module, "role", "")
        if role == "dke":
            if state["dke"] is None:
                mod = rec.module
                state["dke"] = lambda: DkeModel(mod.cfg, mod.ctx.vehicle, mod.ctx.site or None, mod.ctx.mission)
            t = rec.t_ns
            if state["last_keep"] is None or t - state["last_keep"] >= KEEP_EVERY_NS or state["pending"] == t:
                state["last_keep"] = t
                samples[t] = (rec.module.model.ar.A.copy(), state["thrust"], state["phase"], state["engines"])
        elif role == "gnc":
            tel = rec.result.messages.get(T_TEL)
            if tel is not None:
                name = str(tel.mode_name)
                if name != state["phase"]:
                    if state["phase"]:
                        switches.append((rec.t_ns, state["phase"], name))
                    timeline.append((rec.t_ns, name))
                    state["phase"] = name
                    state["pending"] = rec.t_ns + 125_000_000  # keep the next DKE instant
                state["engines"] = int(tel.engines_active)
        elif role == "act":
            at = rec.result.messages.get(T_ACT_TEL)
            if at is not None:
                state["thrust"] = float(sum(at.thrust_me_n))

    tmp = out_dir or tempfile.mkdtemp(prefix="atlas_linref_")
    summary = run_composed(scen, os.path.join(tmp, "reference"), monitor=monitor)
    t_end = int(round(summary["t_end_s"] * 1e9))
    phases = []
    for k, (t0, name) in enumerate(timeline):
        t1 = timeline[k + 1][0] if k + 1 < len(timeline) else t_end
        phases.append((name, t0, t1))
    return Reference(samples, switches, phases, state["dke"], scen, summary)


def nearest(ref: Reference, t_ns: int) -> int:
    keys = np.fromiter(ref.samples.keys(), dtype=np.int64)
    return int(keys[np.argmin(np.abs(keys - t_ns))])


def default_points(ref: Reference) -> list[tuple[str, int]]:
    """(label, t_ns): the middle of each powered phase and the first instant after each switch."""
    pts = []
    for name, t0, t1 in ref.phases:
        if name in ("coast", "touchdown"):
            continue
        pts.append((f"{name} middle", (t0 + t1) // 2))
    for t, a, b in ref.switches:
        if b in ("touchdown",):
            continue
        pts.append((f"{a} -> {b}", t + 125_000_000))
    pts.sort(key=lambda p: p[1])
    return pts


def flight_duration_s(ref: Reference) -> float:
    """Duration [s] of the reference flight, from its first phase to its end."""
    return (max(t1 for _n, _t0, t1 in ref.phases) - min(t0 for _n, t0, _t1 in ref.phases)) * 1e-9


def point(ref: Reference, t_ns: int) -> OperatingPoint:
    """The operating point of the kept instant nearest to t_ns."""
    k = nearest(ref, t_ns)
    arena, thrust, phase, engines = ref.samples[k]
    dke = ref.dke_factory()
    dke.ar.A[:] = arena
    M = dke.ar.M
    from atlas_dke.massprops import I_J

    J = np.array(M[I_J : I_J + 9]).reshape(3, 3)
    from atlas_dke import dynamics as dyn

    mass = float(dyn.mass_at(dke.ar.F, k * 1e-9))
    return OperatingPoint(
        t_s=k * 1e-9, dke=dke, thrust_N=thrust, mass_kg=mass, inertia_B_kgm2=J, phase=phase, engines_active=engines
    )
