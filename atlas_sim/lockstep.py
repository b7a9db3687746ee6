"""Lockstep protocol messages (atlas_msgs Step/Done/Register), shared by both run modes.

See atlas_msgs/LOCKSTEP.md for the protocol as an outside node sees it.
"""
from __future__ import annotations

import json
import os

from atlas_msgs.msg import Done, Register, Step, StepItem
from rosgraph_msgs.msg import Clock

from atlas_core.interfaces import LOCKSTEP_PROTOCOL
from atlas_io.msgutil import header, stamp


def step_msg(t_ns: int, index: int, steps) -> Step:
    items = [StepItem(module=s.module, due_outputs=sorted(s.due_outputs),
                      input_topics=[tp for tp, _ in s.input_counts],
                      input_counts=[int(c) for _, c in s.input_counts]) for s in steps]
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=items, shutdown=False, reason="")


def _recorder_item(expected: dict[str, int]) -> StepItem:
    return StepItem(module="__recorder__", due_outputs=[], input_topics=sorted(expected),
                    input_counts=[int(expected[k]) for k in sorted(expected)])


def shutdown_msg(t_ns: int, index: int, reason: str, expected: dict[str, int]) -> Step:
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=[_recorder_item(expected)],
                shutdown=True, reason=reason)


def drain_msg(t_ns: int, index: int, expected: dict[str, int]) -> Step:
    """Before the shutdown: a Step for the recorder alone with the message counts published;
    it answers with a Done (module ``__recorder__``, this index) once it holds them all."""
    return Step(header=header(t_ns), t_ns=int(t_ns), index=int(index), items=[_recorder_item(expected)],
                shutdown=False, reason="drain")


def done_msg(module: str, t_ns: int, index: int, compute_ns: int, published: dict[str, int],
             terminate: bool = False, outcome: str = "", error: str = "") -> Done:
    topics = sorted(published)
    return Done(header=header(t_ns), module=module, index=int(index), t_ns=int(t_ns), compute_ns=int(compute_ns),
                output_topics=topics, published_counts=[int(published[t]) for t in topics],
                terminate=bool(terminate), outcome=outcome, error=error)


def clock_msg(t_ns: int) -> Clock:
    return Clock(clock=stamp(t_ns))


def register_msg(module: str, pubs: dict[str, str], subs: dict[str, str]) -> Register:
    from atlas_sim.recorder import type_hash
    return Register(module=module, protocol=LOCKSTEP_PROTOCOL, pid=os.getpid(),
                    pub_topics=list(pubs), pub_types=list(pubs.values()),
                    pub_type_hashes=[type_hash(t) for t in pubs.values()],
                    sub_topics=list(subs), sub_types=list(subs.values()),
                    sub_type_hashes=[type_hash(t) for t in subs.values()])
