"""Open-loop replay of one node against a bag: ``./atlas replay BAG --node NAME [--command CMD]``.

Purpose
    Re-run one module of a recorded run (our own module class, or a candidate process)
    against the input messages recorded in the bag, under the same lockstep schedule and
    latencies, and report the first divergence of its outputs from the recorded ones.

How
    The scenario comes from the bag metadata (``atlas.scenario_yaml``, seed included),
    optionally changed by ``--set KEY=VALUE``; its Plan gives the stops. At every stop
    where the node is due, it is handed exactly the recorded input messages that the plan
    says are due (cumulative input counts; the recorded messages of each topic in stamp
    order), and its outputs of that instant are compared with the recorded messages of
    the same topic and instant: first as canonical CDR bytes, then, if those differ,
    field by field (both decoded by the rosbags typestore) to name the first differing
    field (``throttle[1]``) with both values. Floats are compared exactly unless
    ``--rtol`` / ``--atol`` are given. The node's events (``/atlas/events`` with
    ``source`` = the node name) are compared in order as well (``--ignore-events``).

    - Without ``--command``: the module class of the scenario runs in this process
      (atlas_sim.run.runtime.ModuleHost).
    - With ``--command CMD``: CMD runs as a process in a ROS domain of its own, with the
      environment the launcher gives (atlas_msgs/LOCKSTEP.md); this process is the
      lockstep master and the publisher of the recorded inputs (published before each
      Step), and receives the outputs by subscription.

Exit status
    0 nothing diverged; 1 an output diverged (topic, sim time, field, both values are
    printed); 2 usage or bag error (including a module class that cannot be built from
    the bag's scenario and the --set changes); 3 the replayed node failed while running
    (raised, died, missed the watchdog, failed the handshake).

Layout
    ``bag`` (recording, scenario and --set), ``compare`` (first difference), ``runners``
    (in-process module, or a command through atlas_sim.ros.master.LockstepMaster), here the
    replay loop; ``cli`` the command line.

Limitations
    Open loop: the node's outputs never reach the other modules. A run that was cut
    short is replayed up to the last instant whose inputs and outputs are in the bag.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time

from atlas_core.config import ConfigError
from atlas_core.interfaces import EVENTS_TOPIC
from atlas_sim.replay.bag import Recording, apply_set, load_recording, scenario_of
from atlas_sim.replay.compare import EVENT_TYPE, Divergence, compare, decode, first_difference, to_rclpy
from atlas_sim.replay.errors import EXIT_DIVERGED, EXIT_NODE_FAILED, EXIT_SAME, EXIT_USAGE, NodeFailed, ReplayError
from atlas_sim.replay.runners import CommandRunner, InProcessRunner

__all__ = [
    "replay",
    "Recording",
    "load_recording",
    "apply_set",
    "scenario_of",
    "first_difference",
    "compare",
    "decode",
    "to_rclpy",
    "Divergence",
    "ReplayError",
    "NodeFailed",
    "InProcessRunner",
    "CommandRunner",
    "EXIT_SAME",
    "EXIT_DIVERGED",
    "EXIT_USAGE",
    "EXIT_NODE_FAILED",
]


def replay(
    bag: str,
    node: str,
    command: str | list[str] | None = None,
    sets=(),
    seed: int | None = None,
    rtol: float = 0.0,
    atol: float = 0.0,
    ignore_events: bool = False,
    run_dir: str | None = None,
    handshake_timeout_s: float | None = None,
    watchdog_s: float | None = None,
    keep_going: bool = False,
) -> dict:
    """Replay ``node`` of the run in ``bag``; return the report (see ``main`` for its keys).

    Raises ReplayError (bag or usage) and NodeFailed (the node could not run).
    """
    from atlas_sim.run.scenario import _command
    from atlas_sim.run.schedule import Plan

    wall0 = time.perf_counter()
    rec = load_recording(bag)
    scen = scenario_of(rec, sets, seed)
    limits = {k: v for k, v in (("handshake_timeout_s", handshake_timeout_s), ("watchdog_s", watchdog_s)) if v}
    if limits:
        scen = dataclasses.replace(scen, **limits)
    try:
        plan = Plan(scen)
    except ConfigError as exc:
        raise ReplayError(f"scenario of the bag refused: {exc}") from exc
    if node not in plan.modules:
        raise ReplayError(f"--node {node}: no such module in scenario {scen.name} (modules: {', '.join(plan.modules)})")
    in_topics, out_topics = plan.inputs[node], plan.outputs[node]
    for tp in (*in_topics, *out_topics):
        if tp not in rec.messages:
            raise ReplayError(f"{rec.path}: topic {tp} of {node} is not in the bag")
    types = {tp: plan.links[tp].type for tp in (*in_topics, *out_topics)}
    for tp, ty in types.items():
        if rec.types.get(tp) != ty:
            raise ReplayError(f"{rec.path}: {tp} is recorded as {rec.types.get(tp)}, the scenario says {ty}")
    rec_events = []
    if not ignore_events:
        for t, data in rec.messages.get(EVENTS_TOPIC, []):
            if decode(data, EVENT_TYPE).source == node:
                rec_events.append((t, data))

    tmp_dir = None
    if command is not None:
        try:
            cmd = list(_command(command, "--command"))
        except ConfigError as exc:
            raise ReplayError(str(exc)) from exc
        if run_dir is None:
            run_dir = tmp_dir = tempfile.mkdtemp(prefix=f"atlas-replay-{node}-")
        runner = CommandRunner(scen, plan, node, cmd, run_dir)
    else:
        runner = InProcessRunner(scen, plan, node)

    report = {
        "bag": rec.path,
        "node": node,
        "command": command if command is None or isinstance(command, str) else " ".join(command),
        "scenario": scen.name,
        "seed": scen.seed,
        "recorded_mode": rec.metadata.get("atlas.mode", ""),
        "sets": list(sets),
        "rtol": rtol,
        "atol": atol,
        "diverged": False,
        "divergence": None,
        "divergences": 0,
        "steps": 0,
        "messages_compared": {},
        "events_compared": 0,
        "t_first_s": None,
        "t_last_s": None,
        "end": "",
        "run_dir": run_dir,
    }
    delivered = {tp: 0 for tp in in_topics}
    taken = {tp: 0 for tp in out_topics}
    ev_taken = 0
    period = plan.modules[node].period_ns
    end = f"end of the recorded run (t = {rec.t_end_ns / 1e9:.6f} s)"
    first: Divergence | None = None
    n_div = 0

    def found(d: Divergence) -> bool:
        nonlocal first, n_div
        n_div += 1
        if first is None:
            first = d
        return not keep_going

    failed = None
    try:
        runner.start()
        stop = False
        for index, t in enumerate(plan.stops()):
            if t > rec.t_end_ns:
                break
            ms = next((s for s in plan.instant(t) if s.module == node), None)
            if ms is None:
                continue
            short = [f"{tp} ({len(rec.messages[tp])}/{c})" for tp, c in ms.input_counts if len(rec.messages[tp]) < c]
            short += [
                f"{tp} ({len(rec.messages[tp])}/{taken[tp] + 1})"
                for tp in sorted(ms.due_outputs)
                if len(rec.messages[tp]) <= taken[tp]
            ]
            if short:
                end = f"the bag ends before t = {t / 1e9:.6f} s: recorded messages short on {', '.join(short)}"
                break
            new_inputs = {}
            for tp, c in ms.input_counts:
                if c > delivered[tp]:
                    new_inputs[tp] = [d for _t, d in rec.messages[tp][delivered[tp] : c]]
                    delivered[tp] = c
            outs, events = runner.step(t, index, ms, new_inputs)
            report["steps"] += 1
            if report["t_first_s"] is None:
                report["t_first_s"] = t / 1e9
            report["t_last_s"] = t / 1e9
            for tp in sorted(set(out_topics) | set(outs)):
                got = outs.get(tp, [])
                want = 1 if tp in ms.due_outputs else 0
                if len(got) != want:
                    if found(Divergence(tp, t, "(message count)", f"{want} message(s)", f"{len(got)} message(s)")):
                        stop = True
                        break
                    taken[tp] += want
                    continue
                if not want:
                    continue
                rec_t, rec_data = rec.messages[tp][taken[tp]]
                taken[tp] += 1
                report["messages_compared"][tp] = report["messages_compared"].get(tp, 0) + 1
                d = compare(tp, types[tp], t, rec_data, got[0], rtol, atol)
                if d and found(d):
                    stop = True
                    break
            if stop:
                break
            if not ignore_events:
                for data in events:
                    if ev_taken >= len(rec_events):
                        ev = decode(data, EVENT_TYPE)
                        if found(
                            Divergence(EVENTS_TOPIC, t, "(event)", "no further event", f"{ev.kind} {ev.detail_json}")
                        ):
                            stop = True
                        break
                    d = compare(EVENTS_TOPIC, EVENT_TYPE, t, rec_events[ev_taken][1], data, rtol, atol)
                    ev_taken += 1
                    report["events_compared"] += 1
                    if d and found(d):
                        stop = True
                        break
                if stop:
                    break
                # a recorded event that should have come by now (its stamp lies a period back)
                if ev_taken < len(rec_events) and rec_events[ev_taken][0] + period <= t:
                    ev = decode(rec_events[ev_taken][1], EVENT_TYPE)
                    ev_taken += 1
                    if found(Divergence(EVENTS_TOPIC, t, "(event)", f"{ev.kind} {ev.detail_json}", "no event")):
                        break
        report["end"] = end
    except NodeFailed as exc:
        failed = exc
    finally:
        try:
            runner.stop()
        finally:
            if tmp_dir is not None and failed is None:
                shutil.rmtree(tmp_dir, ignore_errors=True)
                report["run_dir"] = None
    if failed is not None:
        raise failed
    report["diverged"] = first is not None
    report["divergence"] = first.as_dict() if first else None
    report["divergences"] = n_div
    report["wall_s"] = round(time.perf_counter() - wall0, 3)
    report["text"] = (
        first.text(node)
        if first
        else (
            f"no divergence: {node} matched the recording over {report['steps']} steps"
            + (f" (t = {report['t_first_s']:.3f} .. {report['t_last_s']:.3f} s)" if report["steps"] else "")
            + f", {sum(report['messages_compared'].values())} messages, {report['events_compared']} events; {end}"
        )
    )
    return report
