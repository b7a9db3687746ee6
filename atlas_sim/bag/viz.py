"""Visualisation topics derived from a run's data topics, for Foxglove's 3D panel and plots.

Purpose
    Every bag (and the live view) carries, besides the atlas topics, standard ROS 2
    visualisation messages that any ROS tool draws without knowing atlas_msgs:

    ===================================== ============================== =====================
    topic                                 type                           content
    ===================================== ============================== =====================
    /atlas/viz/truth/pose                 geometry_msgs/PoseStamped      lander pose in ``site``
    /atlas/viz/estimate/pose              geometry_msgs/PoseStamped      GNC's estimate of it
    /atlas/viz/truth/path                 nav_msgs/Path                  the flown path
    /atlas/viz/estimate/path              nav_msgs/Path                  the estimated path
    /atlas/viz/truth/markers              visualization_msgs/MarkerArray body, engine thrust, RCS
                                                                         firings, site, HDA
                                                                         targets, matched craters
    /atlas/viz/estimate/markers           visualization_msgs/MarkerArray body at the estimate,
                                                                         GNC's current target
    /atlas/viz/nav_error/position_m       geometry_msgs/Vector3Stamped   estimate - truth, in I
    /atlas/viz/nav_error/position_3sigma_m geometry_msgs/Vector3Stamped  3 sigma of the filter
    /atlas/viz/nav_error/velocity_mps     geometry_msgs/Vector3Stamped   estimate - truth, in I
    /atlas/viz/nav_error/velocity_3sigma_mps geometry_msgs/Vector3Stamped 3 sigma of the filter
    /tf                                   tf2_msgs/TFMessage             site -> lander,
                                                                         site -> lander_estimate
    /rosout                               rcl_interfaces/Log             the events in words
    ===================================== ============================== =====================

    Frame ``site`` is the landing-site frame L (east, north, up, origin at the site);
    ``lander`` and ``lander_estimate`` are the body frame B at the true and estimated pose.
Assumptions
    Derived only from recorded messages, in the recorder's order, so a bag's derived
    topics are the same in every run mode. A message is read, when something derived from
    it is due, as numpy views of the fields of its CDR bytes (``FieldReader``), never
    decoded whole. Poses, TF and navigation errors every
    ``POSE_PERIOD_NS`` of sim time (truth) or ``ESTIMATE_PERIOD_NS``, navigation errors every
    ``NAV_PERIOD_NS``, markers every ``MARKER_PERIOD_NS``, path points every
    ``PATH_POINT_PERIOD_NS`` and a whole path every ``PATH_PERIOD_NS`` and at the end.
Limitations
    The lander is drawn as a box with legs' footprint size, not a mesh. Craters are the
    ones the crater sensor matched in its latest image (catalogue positions).
"""

from __future__ import annotations

import numpy as np

from atlas_core.frames import dcm
from atlas_core.interfaces import EVENTS_TOPIC, T_ACT_TEL, T_CRATERS, T_HDA, T_TEL, T_TRUTH
from atlas_io import viz as vc
from atlas_io.cdr import dtype_of
from atlas_io.cdrbulk import layout
from atlas_sim.events import describe

POSE_PERIOD_NS = 250_000_000  # truth pose and TF
ESTIMATE_PERIOD_NS = 500_000_000  # estimated pose
NAV_PERIOD_NS = 1_000_000_000  # navigation errors
MARKER_PERIOD_NS = 1_000_000_000  # markers
PATH_POINT_PERIOD_NS = 1_000_000_000
PATH_PERIOD_NS = 10_000_000_000

SITE = "site"
POSE_T, POSE_E = "/atlas/viz/truth/pose", "/atlas/viz/estimate/pose"
PATH_T, PATH_E = "/atlas/viz/truth/path", "/atlas/viz/estimate/path"
MARK_T, MARK_E = "/atlas/viz/truth/markers", "/atlas/viz/estimate/markers"
NAV_P, NAV_P3 = "/atlas/viz/nav_error/position_m", "/atlas/viz/nav_error/position_3sigma_m"
NAV_V, NAV_V3 = "/atlas/viz/nav_error/velocity_mps", "/atlas/viz/nav_error/velocity_3sigma_mps"
TF, ROSOUT = "/tf", "/rosout"

VIZ_TOPICS: dict[str, str] = {
    POSE_T: "geometry_msgs/msg/PoseStamped",
    POSE_E: "geometry_msgs/msg/PoseStamped",
    PATH_T: "nav_msgs/msg/Path",
    PATH_E: "nav_msgs/msg/Path",
    MARK_T: "visualization_msgs/msg/MarkerArray",
    MARK_E: "visualization_msgs/msg/MarkerArray",
    NAV_P: "geometry_msgs/msg/Vector3Stamped",
    NAV_P3: "geometry_msgs/msg/Vector3Stamped",
    NAV_V: "geometry_msgs/msg/Vector3Stamped",
    NAV_V3: "geometry_msgs/msg/Vector3Stamped",
    TF: "tf2_msgs/msg/TFMessage",
    ROSOUT: "rcl_interfaces/msg/Log",
}

_FIELDS = {
    T_TRUTH: ("r_bl_l_m", "q_lb", "r_bi_i_m", "v_bi_i_mps"),
    T_TEL: ("r_bl_l_est_m", "q_lb_est", "r_bi_i_est_m", "v_bi_i_est_mps", "cov_diag", "r_target_l_m"),
    T_ACT_TEL: ("thrust_me_n", "rcs_on_time_s"),
    T_CRATERS: ("valid", "n", "r_crater_m_m"),
    T_HDA: ("valid", "r_target_l_m"),
}

_ORANGE, _GREY, _CYAN, _YELLOW = (
    (1.0, 0.55, 0.1, 0.9),
    (0.75, 0.75, 0.78, 1.0),
    (0.2, 0.8, 1.0, 0.5),
    (1.0, 0.9, 0.2, 1.0),
)
_GREEN, _RED, _WHITE = (0.2, 0.9, 0.3, 0.9), (1.0, 0.2, 0.2, 0.9), (1.0, 1.0, 1.0, 0.8)
_LOG_LEVEL = {"abort": 40, "error": 40, "warn": 30}


class FieldReader:
    """Top-level fields of one message type from raw CDR, with the layout cached per shape.

    The layout (atlas_io.cdrbulk.layout) is walked once per distinct message shape (length and
    sequence/string prefixes), then each message is a few numpy views: ~3 us.
    """

    def __init__(self, store, typename: str, fields: tuple[str, ...]):
        self.store, self.typename, self.fields = store, typename, fields
        self._shape = None  # (length, prefixes, {field: spec}, [(offset, prefix bytes)])

    def read(self, raw: bytes) -> dict:
        sh = self._shape
        if sh is None or sh[0] != len(raw) or any(raw[p : p + 4] != v for p, v in sh[2]):
            specs, prefixes = layout(self.store, self.typename, raw)
            sh = self._shape = (
                len(raw),
                {f: specs[f] for f in self.fields if f in specs},
                [(p, raw[p : p + 4]) for p in prefixes],
            )
        out = {}
        for f, (off, t, count, scalar) in sh[1].items():
            if t == "string":
                out[f] = raw[off : off + count].decode("utf-8", "replace")
                continue
            a = np.frombuffer(raw, dtype=dtype_of(t), count=count, offset=off)
            out[f] = a[0].item() if scalar else a
        return out


class _Every:
    """A sim-time decimator: due once in every ``period`` ns bucket of sim time."""

    __slots__ = ("period", "last")

    def __init__(self, period: int):
        self.period, self.last = period, None

    def due(self, t_ns: int) -> bool:
        return self.last is None or t_ns // self.period != self.last // self.period

    def take(self, t_ns: int) -> bool:
        """True (and remembered) when due at t_ns."""
        if self.due(t_ns):
            self.last = t_ns
            return True
        return False


class VizDeriver:
    """Feed it every recorded message in order; it returns the derived ones to record.

    Parameters
    ----------
    vehicle : atlas_core.vehicle.Vehicle
        Engine positions, direction and thrust, RCS layout (what is drawn where).
    site : atlas_core.frames.Site
        The landing-site frame (for the crater catalogue positions, given in M).
    types : dict
        topic -> message type of the data topics (the recorder's).
    act_cycle_s : float
        The RCS command cycle [s] (the ACT telemetry period): scales the firing plumes.
    """

    topics = VIZ_TOPICS  # what it derives, {topic: type}: the recorder adds these connections
    wanted: frozenset[str]  # the recorded topics it reads: ``feed`` ignores every other one

    def __init__(self, vehicle, site, types: dict[str, str], act_cycle_s: float = 0.25):
        from atlas_io.typestore import typestore

        store = typestore()
        self.readers = {tp: FieldReader(store, types[tp], f) for tp, f in _FIELDS.items() if tp in types}
        self.wanted = frozenset((T_TRUTH, T_TEL, EVENTS_TOPIC, *self.readers))
        self.C_LM = np.asarray(site.C_ML).T
        self.r_LM_M_m = np.asarray(site.r_LM_M_m, dtype=float)
        self.eng_r_B = np.asarray(vehicle.engine_positions_B_m, dtype=float)
        self.eng_d_B = np.asarray(vehicle.engine_direction_B, dtype=float)
        self.eng_F = float(vehicle.engine_thrust_max_N)
        self.rcs_r_B, self.rcs_d_B = (np.asarray(a, dtype=float) for a in vehicle.rcs_layout())
        self.act_cycle_s = float(act_cycle_s)
        self.last = {}  # topic -> fields of its latest message
        self.pose, self.mark, self.pt, self.full_path = (
            _Every(p) for p in (POSE_PERIOD_NS, MARKER_PERIOD_NS, PATH_POINT_PERIOD_NS, PATH_PERIOD_NS)
        )
        self.pose_e, self.mark_e, self.pt_e, self.full_path_e = (
            _Every(p) for p in (ESTIMATE_PERIOD_NS, MARKER_PERIOD_NS, PATH_POINT_PERIOD_NS, PATH_PERIOD_NS)
        )
        self.nav = _Every(NAV_PERIOD_NS)
        self.raw = {}  # topic -> raw latest message, not decoded yet
        self.path = {PATH_T: vc.PathEncoder(SITE), PATH_E: vc.PathEncoder(SITE)}  # each pose encoded once
        self.t_last = 0
        self.truth_t = None

    # ------------------------------------------------------------------ feed
    def feed(self, topic: str, t_ns: int, raw) -> list[tuple[str, int, bytes]]:
        """Derived messages (topic, stamp, CDR bytes) that this recorded message completes.

        ``raw``: the CDR bytes of a data topic, read only when something derived from them
        is due; of /atlas/events, the event as the summary lists it (``recorder.event_dict``),
        never decoded again. The recorder feeds only the topics of ``wanted``.
        """
        if topic == T_TRUTH:
            self.t_last = t_ns
            self.truth_t = t_ns
            if self._truth_due(t_ns):
                return self._on_truth(t_ns, self._read(topic, raw))
            return []
        if topic == T_TEL:
            if self._telemetry_due(t_ns):
                return self._on_telemetry(t_ns, self._read(topic, raw))
            self.raw[topic] = raw
            return []
        if topic == EVENTS_TOPIC:
            return [self._event(t_ns, raw)]
        if topic in self.readers:
            self.raw[topic] = raw
        return []

    def _read(self, topic: str, raw: bytes) -> dict:
        f = self.readers[topic].read(raw)
        self.last[topic] = f
        return f

    def _latest(self, topic: str):
        """Fields of the latest message of a side topic (decoded on first use)."""
        raw = self.raw.pop(topic, None)
        if raw is not None:
            return self._read(topic, raw)
        return self.last.get(topic)

    def _truth_due(self, t: int) -> bool:
        # the truth is also needed for the navigation error of the telemetry of the same instant
        return self.pt.due(t) or self.pose.due(t) or self.mark.due(t) or self.full_path.due(t) or self.nav.due(t)

    def _telemetry_due(self, t: int) -> bool:
        return (
            self.pt_e.due(t)
            or self.pose_e.due(t)
            or self.mark_e.due(t)
            or self.full_path_e.due(t)
            or (self.nav.due(t) and self.truth_t == t)
        )

    def finish(self) -> list[tuple[str, int, bytes]]:
        """The whole paths at the end of the run."""
        return [(tp, self.t_last, enc.message(self.t_last)) for tp, enc in self.path.items() if len(enc)]

    # ------------------------------------------------------------------ truth side
    def _on_truth(self, t: int, f: dict) -> list:
        out = []
        p, q = f["r_bl_l_m"], f["q_lb"]
        if self.pt.take(t):
            self.path[PATH_T].append(t, p, q)
        if self.pose.take(t):
            out.append((POSE_T, t, vc.pose_stamped(t, SITE, p, q)))
            tfs = [(SITE, "lander", p, q)]
            est = self._latest(T_TEL)
            if est is not None:
                tfs.append((SITE, "lander_estimate", est["r_bl_l_est_m"], est["q_lb_est"]))
            out.append((TF, t, vc.transforms(t, tfs)))
        if self.mark.take(t):
            out.append((MARK_T, t, vc.marker_array(t, SITE, self._truth_markers(p, q))))
        if self.full_path.take(t):
            out.append((PATH_T, t, self.path[PATH_T].message(t)))
        return out

    @staticmethod
    def _body(ns: str, p, q, color):
        """The lander body as a box, centred 1.5 m up the x_B axis from the body origin."""
        centre = p + dcm(np.asarray(q, dtype=float)) @ np.array([1.5, 0.0, 0.0])
        return vc.marker(ns, 0, vc.CUBE, (3.0, 3.5, 3.5), color, centre, q)

    def _truth_markers(self, p, q) -> list:
        C_LB = dcm(np.asarray(q, dtype=float))
        ms = [self._body("lander", p, q, _GREY), vc.marker("site", 0, vc.CYLINDER, (10.0, 10.0, 0.2), _GREEN)]
        act = self._latest(T_ACT_TEL)
        if act is not None:
            plume_L = -(C_LB @ self.eng_d_B)
            for i, r_B in enumerate(self.eng_r_B):
                frac = float(act["thrust_me_n"][i]) / self.eng_F if i < len(act["thrust_me_n"]) else 0.0
                a = p + C_LB @ r_B
                ms.append(
                    vc.marker(
                        "engine_thrust",
                        i,
                        vc.ARROW,
                        (0.3, 0.6, 0.8),
                        _ORANGE if frac > 0.0 else (0.0, 0.0, 0.0, 0.0),
                        points=np.array([a, a + plume_L * (0.5 + 8.0 * frac)]),
                    )
                )
            on = np.asarray(act["rcs_on_time_s"], dtype=float)
            seg = []
            for j in np.flatnonzero(on > 0.0):
                a = p + C_LB @ self.rcs_r_B[j]
                seg += [a, a - C_LB @ self.rcs_d_B[j] * (1.0 + 4.0 * min(on[j] / self.act_cycle_s, 1.0))]
            ms.append(vc.marker("rcs_firings", 0, vc.LINE_LIST, (0.15, 0.0, 0.0), _CYAN, points=seg))
        hda = self._latest(T_HDA)
        if hda is not None and hda["valid"]:
            ms.append(vc.marker("hda_targets", 0, vc.SPHERE_LIST, (4.0, 4.0, 4.0), _YELLOW, points=hda["r_target_l_m"]))
        cr = self._latest(T_CRATERS)
        if cr is not None:
            n = int(cr["n"]) if cr["valid"] else 0
            r_M = np.asarray(cr["r_crater_m_m"], dtype=float)[: 3 * n].reshape(n, 3)
            pts = (r_M - self.r_LM_M_m) @ self.C_LM.T
            ms.append(vc.marker("craters_matched", 0, vc.SPHERE_LIST, (20.0, 20.0, 20.0), _WHITE, points=pts))
        return ms

    # ------------------------------------------------------------------ estimate side
    def _on_telemetry(self, t: int, f: dict) -> list:
        self.raw.pop(T_TEL, None)
        out = []
        p, q = f["r_bl_l_est_m"], f["q_lb_est"]
        if self.pt_e.take(t):
            self.path[PATH_E].append(t, p, q)
        if self.pose_e.take(t):
            out.append((POSE_E, t, vc.pose_stamped(t, SITE, p, q)))
        if self.truth_t == t and self.nav.take(t):
            out += self._nav_error(t, f)
        if self.mark_e.take(t):
            out.append(
                (
                    MARK_E,
                    t,
                    vc.marker_array(
                        t,
                        SITE,
                        [
                            self._body("lander_estimate", p, q, (0.3, 0.5, 1.0, 0.45)),
                            vc.marker("gnc_target", 0, vc.SPHERE, (3.0, 3.0, 3.0), _RED, f["r_target_l_m"]),
                        ],
                    ),
                )
            )
        if self.full_path_e.take(t):
            out.append((PATH_E, t, self.path[PATH_E].message(t)))
        return out

    def _nav_error(self, t: int, f: dict) -> list:
        tr = self.last.get(T_TRUTH)
        if tr is None or self.truth_t != t:
            return []
        cov = np.asarray(f["cov_diag"], dtype=float)
        if cov.size < 6:
            return []
        s3 = 3.0 * np.sqrt(np.maximum(cov[:6], 0.0))
        frame = "moon_inertial"
        return [
            (NAV_P, t, vc.vector3_stamped(t, frame, f["r_bi_i_est_m"] - tr["r_bi_i_m"])),
            (NAV_P3, t, vc.vector3_stamped(t, frame, s3[:3])),
            (NAV_V, t, vc.vector3_stamped(t, frame, f["v_bi_i_est_mps"] - tr["v_bi_i_mps"])),
            (NAV_V3, t, vc.vector3_stamped(t, frame, s3[3:6])),
        ]

    # ------------------------------------------------------------------ events
    def _event(self, t: int, event: dict):
        """The /rosout line of an event ({t_s, source, kind, detail})."""
        text = describe(event["kind"], event["detail"])
        level = next((lv for k, lv in _LOG_LEVEL.items() if k in event["kind"]), 20)
        return (ROSOUT, t, vc.log(t, level, event["source"], text))


def viz_for(scen) -> VizDeriver:
    """The deriver of a scenario's run: its vehicle, site and recorded topic types."""
    from atlas_core.frames import Site
    from atlas_sim.bag.recorder import recorded_topics

    site = Site(scen.site["lat_deg"], scen.site["lon_deg"], scen.site.get("height_m", 0.0))
    cycle = next((ln.period_ns / 1e9 for ln in scen.links if ln.topic == T_ACT_TEL), 0.25)
    return VizDeriver(scen.vehicle, site, recorded_topics(scen), act_cycle_s=cycle)
