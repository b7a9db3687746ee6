"""The contract between a module and the atlas runtime (both run modes).

A module is a class with a fixed interface, stepped by the runtime at the instants
that the schedule gives. It receives, per input topic, the messages that became due
since its previous step (oldest first), and must return exactly one message for each
output topic that is due at this step (the runtime passes the set), plus any number of
events. It never reads a clock; ``t_ns`` is the sim time of the instant.

The same object runs inside the composed runner (one process, no DDS) and inside the
generic ROS 2 node (``python -m atlas_sim.ros.node``): module code imports atlas_msgs
message classes but never rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any
from collections.abc import Mapping, Sequence

from atlas_core.vehicle import Vehicle


@dataclass
class RunContext:
    """What a module learns about the run when it is built."""

    name: str  # module name in the scenario, e.g. "dke"
    seed: int  # run seed; derive streams with atlas_core.seeding.stream
    period_ns: int  # the module's period
    offset_ns: int  # the module's offset
    output_period_ns: Mapping[str, int]  # period of each output topic it publishes
    site: Mapping[str, float]  # landing site: lat_deg, lon_deg, height_m
    vehicle: Vehicle = field(default_factory=Vehicle)  # shared vehicle description (scenario key vehicle:)
    mission: Mapping[str, Any] = field(default_factory=dict)  # scenario key mission: (initial orbit, site downrange...)
    scenario_name: str = ""
    t_max_ns: int = 0
    faults: tuple = ()  # the scenario's faults of the units this module owns (atlas_core.faults.Fault)


@dataclass
class StepResult:
    """What one step of a module produced."""

    messages: dict[str, Any] = field(default_factory=dict)  # topic -> message (the due topics)
    events: list[Any] = field(default_factory=list)  # atlas_msgs/Event, recorded on /atlas/events
    terminate: bool = False  # a terminal event ends the run after this instant
    outcome: str = ""  # with terminate


class Module:
    """Base class of atlas modules. Subclasses set ``role`` and implement ``step``."""

    role: str = ""
    #: the frozen dataclass of ``modules.<name>.params`` (atlas_core.config.build); the scenario
    #: is validated against it before anything starts. None: the params are a free mapping.
    Params: type | None = None

    def __init__(self, params: Mapping[str, Any], ctx: RunContext):
        self.params = params
        self.ctx = ctx

    def step(self, t_ns: int, inbox: Mapping[str, Sequence[Any]], due: frozenset[str]) -> StepResult:
        raise NotImplementedError


class ModuleError(RuntimeError):
    """A module could not be built or stepped; the message names the cause."""
