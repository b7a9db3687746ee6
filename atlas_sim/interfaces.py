"""The standard atlas interface: which module role publishes which topic, for whom.

Each link is one topic with one producer role, a message type, a default period and
latency, and the roles that consume it. A scenario may override ``period_s``,
``offset_s``, ``latency_s`` and ``enabled`` per topic under ``links:``. Module
periods and link figures together make the schedule (atlas_sim.schedule).

Every module publishes exactly one message on each of its enabled output topics at
every instant where that topic is due; ``/atlas/events`` is the one topic with a
variable count (recorded, consumed by nobody).
"""
from __future__ import annotations

from dataclasses import dataclass

EVENTS_TOPIC = "/atlas/events"
CLOCK_TOPIC = "/clock"
STEP_TOPIC = "/atlas/lockstep/step"
DONE_TOPIC = "/atlas/lockstep/done"
REGISTER_TOPIC = "/atlas/lockstep/register"
LOCKSTEP_PROTOCOL = "atlas-lockstep/1"

# Fixed in-instant order (ATLAS simStep): DKE output -> SEN -> GNC -> ACT.
ROLE_ORDER = ("dke", "sen", "gnc", "act")


@dataclass(frozen=True)
class LinkSpec:
    topic: str
    type: str                 # "atlas_msgs/msg/TruthState"
    producer: str             # role
    consumers: tuple[str, ...]
    period_s: float | None    # None: the producer's period
    latency_s: float = 0.0
    offset_s: float = 0.0
    enabled: bool = True


def _l(topic, type_, producer, consumers, period_s=None, latency_s=0.0, enabled=True):
    return LinkSpec(topic, f"atlas_msgs/msg/{type_}", producer, tuple(consumers), period_s, latency_s, 0.0, enabled)


STANDARD_LINKS: tuple[LinkSpec, ...] = (
    # DKE truth and the ideal IMU inputs
    _l("/atlas/dke/truth", "TruthState", "dke", ["sen"]),
    _l("/atlas/dke/imu_ideal", "ImuIdeal", "dke", ["sen"]),
    # sensors
    _l("/atlas/sen/imu", "ImuMeasurement", "sen", ["gnc"]),
    _l("/atlas/sen/star_tracker", "StarTracker", "sen", ["gnc"], 0.5, 0.125),
    _l("/atlas/sen/craters", "CraterBearings", "sen", ["gnc"], 1.0, 0.25),
    _l("/atlas/sen/vo", "VisualOdometry", "sen", ["gnc"], 1.0, 0.25),
    _l("/atlas/sen/hda", "HdaTarget", "sen", ["gnc"], 0.5, 0.5),
    _l("/atlas/sen/radar_altimeter", "Altimeter", "sen", ["gnc"], 0.25, 0.0),
    _l("/atlas/sen/laser_altimeter", "Altimeter", "sen", ["gnc"], 0.25, 0.0),
    _l("/atlas/sen/doppler", "DopplerRadar", "sen", ["gnc"], 0.25, 0.0),
    _l("/atlas/sen/lcns", "LcnsMeasurement", "sen", ["gnc"], 1.0, 0.0, enabled=False),
    # flight software
    _l("/atlas/gnc/me_cmd", "MainEngineCommand", "gnc", ["act"], 0.25),
    _l("/atlas/gnc/rcs_cmd", "RcsCommand", "gnc", ["act"], 0.25),
    _l("/atlas/gnc/telemetry", "GncTelemetry", "gnc", []),
    # actuators
    _l("/atlas/act/profile", "ActuatorProfile", "act", ["dke"]),
    _l("/atlas/act/telemetry", "ActuatorTelemetry", "act", []),
    _l("/atlas/act/gauging", "PropellantGauging", "act", ["gnc"], 1.0, 0.0),
)


def standard_links() -> dict[str, LinkSpec]:
    return {l.topic: l for l in STANDARD_LINKS}
