"""The standard atlas interface: which module role publishes which topic, for whom.

Each link is one topic with one producer role, a message type, a default period and
latency, and the roles that consume it. A scenario may override ``period_s``,
``offset_s``, ``latency_s`` and ``enabled`` per topic under ``links:``. Module
periods and link figures together make the schedule (atlas_sim.run.schedule).

Every role of ``ROLE_ORDER`` but the ``OPTIONAL_ROLES`` has exactly one module in a
scenario; an optional role has at most one, and none by default. An optional role has no
reference implementation: its module is an outside node (``command:``) or a class of the
scenario's. Where its module is present, the links say what changes, as data: a link whose
``taken_over_by`` names it is produced by it in place of ``producer`` (same type, period
and latency; the producer's module does not see the topic in its outputs), and a link whose
``optional_consumers`` name it is consumed by it as well (and must fly). Without the module
the links are exactly those of the four required roles.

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

# Topic names of the standard links (module adapters import these, never spell them out).
T_TRUTH = "/atlas/dke/truth"
T_IMU_IDEAL = "/atlas/dke/imu_ideal"
T_IMU = "/atlas/sen/imu"
T_ST = "/atlas/sen/star_tracker"
T_CRATERS = "/atlas/sen/craters"
T_VO = "/atlas/sen/vo"
T_HDA = "/atlas/sen/hda"
T_RALT = "/atlas/sen/radar_altimeter"
T_LALT = "/atlas/sen/laser_altimeter"
T_DOPPLER = "/atlas/sen/doppler"
T_LCNS = "/atlas/sen/lcns"
T_ME = "/atlas/gnc/me_cmd"
T_RCS = "/atlas/gnc/rcs_cmd"
T_TEL = "/atlas/gnc/telemetry"
T_PROFILE = "/atlas/act/profile"
T_ACT_TEL = "/atlas/act/telemetry"
T_GAUGE = "/atlas/act/gauging"
# rendered camera images (off unless the SEN module renders: modules.<sen>.params.camera.render)
T_CRATER_IMAGE = "/atlas/sen/crater_camera/image"
T_CRATER_INFO = "/atlas/sen/crater_camera/camera_info"
T_VO_IMAGE = "/atlas/sen/vo_camera/image"
T_VO_INFO = "/atlas/sen/vo_camera/camera_info"
# the performance models' measurements beside an image-based path (absnav/relnav.source: image)
T_CRATERS_MODEL = "/atlas/sen/craters_model"
T_VO_MODEL = "/atlas/sen/vo_model"

# Fixed in-instant order (ATLAS simStep): DKE output -> SEN -> GNC -> ACT, with the optional
# vision processing (VIS: images in, crater measurements out) between the sensors and the GNC.
ROLE_ORDER = ("dke", "sen", "vis", "gnc", "act")
# Roles a scenario may leave out (at most one module each; none by default).
OPTIONAL_ROLES = ("vis",)
# The roles whose modules may end a run (StepResult.terminate): the DKE at touchdown or a
# crash, the flight software at an abort it declares (an engine out that leaves too
# little thrust to land).
ROLES_MAY_END = ("dke", "gnc")


@dataclass(frozen=True)
class RoleModule:
    """The reference implementation of a role, as ``"package.module:Name"`` strings.

    ``cls`` is the module class a scenario gets when it names no ``class:``; ``params`` is
    that class's ``Params`` (the schema of ``modules.<name>.params``), named here so that a
    scenario is validated without importing the models. atlas_core imports neither.
    """

    cls: str
    params: str


REFERENCE_MODULES = {
    "dke": RoleModule("atlas_dke.module:DkeModule", "atlas_dke.params:Params"),
    "sen": RoleModule("atlas_sen.module:SenModule", "atlas_sen.params:Params"),
    "gnc": RoleModule("atlas_gnc.module:GncModule", "atlas_gnc.params:Params"),
    "act": RoleModule("atlas_act.module:ActModule", "atlas_act.params:Params"),
}


@dataclass(frozen=True)
class LinkSpec:
    topic: str
    type: str  # "atlas_msgs/msg/TruthState"
    producer: str  # role
    consumers: tuple[str, ...]
    period_s: float | None  # None: the producer's period
    latency_s: float = 0.0
    offset_s: float = 0.0
    enabled: bool = True
    # a dotted path into the producer module's params whose value, when true (or equal to the
    # value after "="), turns the link on where the scenario's links: does not say (e.g.
    # "camera.render", "absnav.source=image"); "" for none
    enabled_by: str = ""
    # an optional role that produces the link in place of ``producer`` where the scenario has
    # a module of it (same type, period, offset and latency); "" for none
    taken_over_by: str = ""
    # optional roles that consume the link where the scenario has a module of them; the link
    # must then fly (a scenario that turns it off is refused)
    optional_consumers: tuple[str, ...] = ()


def _l(topic, type_, producer, consumers, period_s=None, latency_s=0.0, **kw):
    type_ = type_ if "/" in type_ else f"atlas_msgs/msg/{type_}"
    return LinkSpec(topic, type_, producer, tuple(consumers), period_s, latency_s, **kw)


_IMAGES = {"enabled": False, "enabled_by": "camera.render"}  # the camera images: on where SEN renders
_VIS = ("vis",)


STANDARD_LINKS: tuple[LinkSpec, ...] = (
    # DKE truth and the ideal IMU inputs
    _l(T_TRUTH, "TruthState", "dke", ["sen"]),
    _l(T_IMU_IDEAL, "ImuIdeal", "dke", ["sen"]),
    # sensors
    _l(T_IMU, "ImuMeasurement", "sen", ["gnc"]),
    _l(T_ST, "StarTracker", "sen", ["gnc"], 0.5, 0.125),
    # crater bearings: SEN's performance model, or a vision module's craters found in the images
    _l(T_CRATERS, "CraterBearings", "sen", ["gnc"], 1.0, 0.25, taken_over_by="vis"),
    _l(T_VO, "VisualOdometry", "sen", ["gnc"], 1.0, 0.25),
    _l(T_HDA, "HdaTarget", "sen", ["gnc"], 0.5, 0.5),
    _l(T_RALT, "Altimeter", "sen", ["gnc"], 0.25, 0.0),
    _l(T_LALT, "Altimeter", "sen", ["gnc"], 0.25, 0.0),
    _l(T_DOPPLER, "DopplerRadar", "sen", ["gnc"], 0.25, 0.0),
    _l(T_LCNS, "LcnsMeasurement", "sen", ["gnc"], 1.0, 0.0, enabled=False),
    # camera images, recorded, taken at the epochs of the crater and VO measurements; a vision
    # module consumes the crater camera's
    _l(T_CRATER_IMAGE, "sensor_msgs/msg/Image", "sen", [], 1.0, 0.0, **_IMAGES, optional_consumers=_VIS),
    _l(T_CRATER_INFO, "sensor_msgs/msg/CameraInfo", "sen", [], 1.0, 0.0, **_IMAGES, optional_consumers=_VIS),
    _l(T_VO_IMAGE, "sensor_msgs/msg/Image", "sen", [], 1.0, 0.0, **_IMAGES),
    _l(T_VO_INFO, "sensor_msgs/msg/CameraInfo", "sen", [], 1.0, 0.0, **_IMAGES),
    # the performance model beside the image path, for the comparison of ./atlas analyze
    _l(T_CRATERS_MODEL, "CraterBearings", "sen", [], 1.0, 0.25, enabled=False, enabled_by="absnav.source=image"),
    _l(T_VO_MODEL, "VisualOdometry", "sen", [], 1.0, 0.25, enabled=False, enabled_by="relnav.source=image"),
    # flight software
    _l(T_ME, "MainEngineCommand", "gnc", ["act"], 0.25),
    _l(T_RCS, "RcsCommand", "gnc", ["act"], 0.25),
    # a vision module's pose prior: it runs before the GNC in the instant, so at t it has the
    # telemetry of the GNC's steps before t (latency 0 from a later role: its next step)
    _l(T_TEL, "GncTelemetry", "gnc", [], optional_consumers=_VIS),
    # actuators
    _l(T_PROFILE, "ActuatorProfile", "act", ["dke"]),
    _l(T_ACT_TEL, "ActuatorTelemetry", "act", []),
    _l(T_GAUGE, "PropellantGauging", "act", ["gnc"], 1.0, 0.0),
)


def standard_links() -> dict[str, LinkSpec]:
    return {l.topic: l for l in STANDARD_LINKS}
