"""The atlas_sen adapter: truth and ideal IMU increments in, sensor measurements out.

``SenModule.step`` converts the inbox to model inputs (the latest truth into the run's one
preallocated ``Pose``, the IMU increments into the IMU state), samples the due sensors with
a fixed number of draws (IMU, star tracker, altimeters, Doppler) in one kernel call
(``atlas_sen.fixed_sensors``), calls the models of the other due sensors (craters, VO,
HDA, LCNS) and builds each due message from the models' arrays, stamped with the step time
(the measurement epoch; the link latency is the framework's). A sensor whose topic is not in
``ctx.output_period_ns`` does not fly: no model is built and no random number drawn.
Each sensor draws from its own stream ``atlas_core.seeding.stream(seed, name, sensor)``.
"""

from __future__ import annotations

import json

import numpy as np


from atlas_io.messages import (
    Altimeter,
    CraterBearings,
    DopplerRadar,
    Event,
    HdaTarget,
    ImuMeasurement,
    LcnsMeasurement,
    StarTracker,
    VisualOdometry,
    fault_events,
    header,
)
from atlas_sen.absnav import AbsNavModel
from atlas_sen.crater_catalogue import run_catalogue
from atlas_sen.faults import SensorFaults
from atlas_sen.geometry import Pose, mount_dcm
from atlas_sen.fixed_sensors import O_DOP, O_IMU, O_LALT, O_RALT, O_ST, R_DOP, R_ST, FixedSensors
from atlas_sen.hda import HdaModel
from atlas_sen.imu import ImuModel
from atlas_sen.lcns import LcnsModel
from atlas_sen.params import Params
from atlas_sen.ranging import AltimeterModel, DopplerModel
from atlas_sen.relnav import RelNavModel
from atlas_sen.star_tracker import StarTrackerModel
from atlas_core.config import build
from atlas_core.frames import R_MOON_MEAN_M, dcm_to_quat
from atlas_core.module import Module, StepResult
from atlas_io.msgutil import stamp_ns
from atlas_io.cdr import lean_class
from atlas_core.seeding import stream

from atlas_core.interfaces import (  # the standard links' topic names
    T_TRUTH,
    T_IMU_IDEAL,
    T_IMU,
    T_ST,
    T_CRATERS,
    T_VO,
    T_HDA,
    T_RALT,
    T_LALT,
    T_DOPPLER,
    T_LCNS,
    T_CRATER_IMAGE,
    T_CRATER_INFO,
    T_VO_IMAGE,
    T_VO_INFO,
    T_CRATERS_MODEL,
    T_VO_MODEL,
)

_Z3 = np.zeros(3)
# the order in which a step builds its messages (an image before the measurement made from it)
TOPICS = (T_IMU, T_ST, T_CRATER_IMAGE, T_CRATER_INFO, T_CRATERS, T_CRATERS_MODEL, T_VO_IMAGE, T_VO_INFO, T_VO)
TOPICS += (T_VO_MODEL, T_HDA, T_RALT, T_LALT, T_DOPPLER, T_LCNS)
Image = lean_class("sensor_msgs/msg/Image")
CameraInfo = lean_class("sensor_msgs/msg/CameraInfo")


def load_truth(pose: Pose, msg) -> None:
    """The one TruthState -> Pose conversion, into the run's preallocated pose."""
    pose.load(
        stamp_ns(msg.header) * 1e-9,
        msg.r_bi_i_m,
        msg.v_bi_i_mps,
        msg.q_ib,
        msg.omega_bi_b_radps,
        msg.r_bl_l_m,
        msg.v_bl_l_mps,
        msg.q_lb,
        float(msg.altitude_m),
    )


class SenModule(Module):
    role = "sen"
    Params = Params  # the schema of modules.<name>.params (scenario validation builds it)

    def __init__(self, params, ctx):
        super().__init__(params, ctx)
        self.cfg = p = build(Params, params, f"modules.{ctx.name}.params")
        flies = set(ctx.output_period_ns)
        seed, name = ctx.seed, ctx.name
        site = ctx.site or {}
        lat, lon, hgt = (
            float(site.get("lat_deg", 0.0)),
            float(site.get("lon_deg", 0.0)),
            float(site.get("height_m", 0.0)),
        )
        self.imu = ImuModel(p.imu, stream(seed, name, "imu")) if T_IMU in flies else None
        self.st = StarTrackerModel(p.star_tracker, stream(seed, name, "star_tracker")) if T_ST in flies else None
        self.absnav = None
        # the cameras take images where their topics fly or an image-based path needs them
        crater_cam = (
            T_CRATER_IMAGE in flies or T_CRATER_INFO in flies or (T_CRATERS in flies and p.absnav.source == "image")
        )
        vo_cam = T_VO_IMAGE in flies or T_VO_INFO in flies or (T_VO in flies and p.relnav.source == "image")

        def catalogue():
            """The run's crater catalogue: every instance has the same craters (the seed's)."""
            return run_catalogue(p.absnav.catalogue, seed, name, lat, lon, hgt)

        image_abs = T_CRATERS in flies and p.absnav.source == "image"
        image_vo = T_VO in flies and p.relnav.source == "image"
        if (T_CRATERS in flies and not image_abs) or T_CRATERS_MODEL in flies:
            self.absnav = AbsNavModel(p.absnav, stream(seed, name, "craters"), catalogue())
        self.crater_camera = self.vo_camera = None
        if crater_cam or vo_cam:
            from atlas_sen.cameras import NavCamera  # the renderer's kernels load only where images are taken

            # the cameras' own catalogue (AbsNav sizes its buffers by the tiles its own window draws)
            cam = (p.camera, (lat, lon), R_MOON_MEAN_M + hgt, seed, catalogue())
            self.crater_camera = NavCamera("crater_camera", p.absnav, *cam) if crater_cam else None
            self.vo_camera = NavCamera("vo_camera", p.relnav, *cam) if vo_cam else None
        self.image_absnav = self.image_vo = None
        if image_abs:  # craters found in the crater camera's image, matched to the on-board map
            from atlas_sen.vision.craters import ImageAbsNav

            res = int(p.camera.resolution_px)
            self.image_absnav = ImageAbsNav(p.absnav_image, catalogue(), p.absnav.fov_deg, res)
        if image_vo:  # features tracked in the VO camera's images
            from atlas_sen.vision.features import ImageVo

            self.image_vo = ImageVo(p.relnav_image, p.relnav.fov_deg, int(p.camera.resolution_px))
        self._q_bc_vo = dcm_to_quat(mount_dcm(p.relnav.boresight_b, p.relnav.right_b))
        self.relnav = (
            RelNavModel(p.relnav, stream(seed, name, "vo"))
            if (T_VO in flies and not image_vo) or T_VO_MODEL in flies
            else None
        )
        self.hda = HdaModel(p.hda, stream(seed, name, "hda")) if T_HDA in flies else None
        self.ralt = (
            AltimeterModel(p.radar_altimeter, stream(seed, name, "radar_altimeter")) if T_RALT in flies else None
        )
        self.lalt = (
            AltimeterModel(p.laser_altimeter, stream(seed, name, "laser_altimeter")) if T_LALT in flies else None
        )
        self.doppler = DopplerModel(p.doppler, stream(seed, name, "doppler")) if T_DOPPLER in flies else None
        self.lcns = LcnsModel(p.lcns, stream(seed, name, "lcns")) if T_LCNS in flies else None
        self._truth = None
        self._pose = Pose.buffer()  # loaded from the latest truth when a due sensor first needs it
        self.fixed = FixedSensors(self.imu, self.st, self.ralt, self.lalt, self.doppler, self._pose.x)
        self._pose_loaded = False
        self._build = {
            T_IMU: self._imu_msg,
            T_ST: self._st_msg,
            T_CRATERS: self._craters_msg,
            T_VO: self._vo_msg,
            T_CRATERS_MODEL: self._model_craters_msg,
            T_VO_MODEL: self._model_vo_msg,
            T_HDA: self._hda_msg,
            T_RALT: self._ralt_msg,
            T_LALT: self._lalt_msg,
            T_DOPPLER: self._doppler_msg,
            T_LCNS: self._lcns_msg,
            T_CRATER_IMAGE: lambda t_ns: self._image_msg(t_ns, self.crater_camera),
            T_CRATER_INFO: lambda t_ns: self._info_msg(t_ns, self.crater_camera),
            T_VO_IMAGE: lambda t_ns: self._image_msg(t_ns, self.vo_camera),
            T_VO_INFO: lambda t_ns: self._info_msg(t_ns, self.vo_camera),
        }
        self._q_bc_abs = dcm_to_quat(mount_dcm(p.absnav.boresight_b, p.absnav.right_b))
        self._events: list = []
        self._plans: dict = {}
        self.faults = SensorFaults(ctx.faults, seed, name, p.doppler.min_beams)

    # ------------------------------------------------------------------ step
    def step(self, t_ns, inbox, due):
        truths = inbox.get(T_TRUTH) or ()
        if truths:
            self._truth = truths[-1]
            self._pose_loaded = False
        if self.imu is not None:
            for m in inbox.get(T_IMU_IDEAL) or ():
                self.imu.accumulate(m.dt_s, m.dtheta_b_rad, m.dv_b_mps)
        self._events = []
        plan = self._plans.get(due)
        if plan is None:
            plan = self._plans[due] = self._plan(due)
        flags, needs_pose, builds = plan
        # the fixed-draw sensors in one kernel call, then every due message in topic order
        have_pose = needs_pose and self.pose() is not None
        self.fixed.step(*flags, have_pose)
        msgs = {topic: build(t_ns) for topic, build in builds}
        if not self.faults.idle:  # the failed sensors' outputs in place of the healthy ones
            started, ended = self.faults.step(t_ns, None if self._truth is None else float(self._truth.altitude_m))
            self.faults.apply(msgs, self._events)
            if started or ended:
                self._events += fault_events(t_ns, self.ctx.name, started, ended)
        return StepResult(messages=msgs, events=self._events)

    def _plan(self, due):
        """What a step with these due topics does: the fixed-sensor flags, whether they need
        the pose, and the message builders in topic order (kept per set of due topics)."""
        flags = (T_IMU in due, T_ST in due, T_RALT in due, T_LALT in due, T_DOPPLER in due)
        return flags, any(flags[1:]), tuple((t, self._build[t]) for t in TOPICS if t in due)

    def pose(self):
        """The pose of the latest truth (None before the first), loaded once per truth."""
        if not self._pose_loaded:
            if self._truth is None:
                return None
            load_truth(self._pose, self._truth)
            self._pose_loaded = True
        return self._pose

    # -------------------------------------------------------------- messages
    # each message is built in one constructor call from the model's arrays (lean
    # messages, atlas_io.messages); an unflown or unavailable sensor gives valid=False
    def _imu_msg(self, t_ns):
        if self.imu is None:
            return ImuMeasurement(header=header(t_ns), valid=False)
        if not self.fixed.imu_valid:  # nothing accumulated
            return ImuMeasurement(header=header(t_ns), valid=False, dt_s=0.0, dtheta_b_rad=_Z3, dv_b_mps=_Z3)
        o = self.fixed.out
        return ImuMeasurement(
            header=header(t_ns),
            valid=bool(o[O_IMU] > 0.0),
            dt_s=float(o[O_IMU]),
            dtheta_b_rad=o[O_IMU + 1 : O_IMU + 4].copy(),
            dv_b_mps=o[O_IMU + 4 : O_IMU + 7].copy(),
        )

    def _st_msg(self, t_ns):
        st, pose = self.st, self.pose()
        if st is None:
            return StarTracker(header=header(t_ns), valid=False)
        ok, q = False, None
        if pose is not None:
            ok, q = bool(self.fixed.res[R_ST]), self.fixed.out[O_ST : O_ST + 4].copy()
        return StarTracker(
            header=header(t_ns),
            valid=ok,
            q_ib_meas=q,
            sigma_cross_rad=st.sigma_cross_rad,
            sigma_about_rad=st.sigma_about_rad,
            boresight_b=st.boresight_B,
        )

    def _image_msg(self, t_ns, cam):
        """sensor_msgs/Image (mono8) of the camera at this step (black before the first truth)."""
        pose = self.pose()
        img = cam.image(pose, t_ns) if pose is not None else np.zeros((cam.N, cam.N), dtype=np.uint8)
        return Image(
            header=header(t_ns, cam.name),
            height=cam.N,
            width=cam.N,
            encoding="mono8",
            is_bigendian=0,
            step=cam.N,
            data=img.reshape(-1),
        )

    def _info_msg(self, t_ns, cam):
        """sensor_msgs/CameraInfo: the pinhole of the camera (no distortion), ROS pixel convention."""
        K, P = cam.intrinsics()
        return CameraInfo(
            header=header(t_ns, cam.name),
            height=cam.N,
            width=cam.N,
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=K,
            r=np.eye(3).reshape(-1),
            p=P,
        )

    def _craters_msg(self, t_ns):
        """The crater fix of the run's AbsNav path (absnav.source): the performance model, or
        the craters found in the crater camera's image."""
        if self.image_absnav is None:
            return self._model_craters_msg(t_ns)
        pose, cam = self.pose(), self.crater_camera
        if pose is None:
            return self._fix_msg(t_ns, None, cam.r_CB_B)
        img = cam.image(pose, t_ns)
        fix = self.image_absnav.measure(img, cam.r_CM_M_m, cam.C_MC, cam.sun_dir_M, float(pose.altitude_m))
        return self._fix_msg(t_ns, fix, cam.r_CB_B)

    def _model_craters_msg(self, t_ns):
        """The crater fix of the performance model (also /atlas/sen/craters_model beside the image path)."""
        if self.absnav is None:
            return CraterBearings(header=header(t_ns), valid=False)
        pose = self.pose()
        return self._fix_msg(t_ns, None if pose is None else self.absnav.measure(pose), self.absnav.r_CB_B)

    def _fix_msg(self, t_ns, fix, r_CB_B):
        if fix is None:
            return CraterBearings(header=header(t_ns), valid=False, q_bc=self._q_bc_abs, r_cb_b_m=r_CB_B)
        return CraterBearings(
            header=header(t_ns),
            valid=fix.valid,
            n=int(fix.sigma_rad.size),
            gsd_m=fix.gsd_m,
            q_bc=self._q_bc_abs,
            r_cb_b_m=r_CB_B,
            los_c=fix.los_C.ravel(),
            r_crater_m_m=fix.r_catalogue_M_m.ravel(),
            sigma_rad=fix.sigma_rad,
            false_match=[bool(x) for x in fix.false_match],
        )

    def _vo_msg(self, t_ns):
        """The VO result of the run's RelNav path (relnav.source): the performance model, or the
        features tracked in the VO camera's images."""
        if self.image_vo is None:
            return self._model_vo_msg(t_ns)
        pose, cam = self.pose(), self.vo_camera
        if pose is None:
            return self._result_msg(t_ns, None, self._q_bc_vo)
        img = cam.image(pose, t_ns)
        return self._result_msg(
            t_ns, self.image_vo.measure(img, cam.r_CM_M_m, cam.C_MC, int(t_ns), float(pose.altitude_m)), self._q_bc_vo
        )

    def _model_vo_msg(self, t_ns):
        """The VO result of the performance model (also /atlas/sen/vo_model beside the image path)."""
        if self.relnav is None:
            return VisualOdometry(header=header(t_ns), valid=False, t_prev_key_ns=int(t_ns))
        pose = self.pose()
        return self._result_msg(t_ns, None if pose is None else self.relnav.measure(pose, int(t_ns)), self.relnav.q_BC)

    def _result_msg(self, t_ns, r, q_bc):
        if r is None:
            return VisualOdometry(header=header(t_ns), valid=False, t_prev_key_ns=int(t_ns), q_bc=q_bc)
        return VisualOdometry(
            header=header(t_ns),
            valid=r.valid,
            tracking_lost=r.tracking_lost,
            t_prev_key_ns=int(r.t_prev_key_ns),
            q_bc=q_bc,
            u_motion_c=r.u_motion_C,
            sigma_rad=r.sigma_rad,
            n_features=int(r.n_features),
        )

    def _hda_msg(self, t_ns):
        pose = self.pose()
        if self.hda is None or pose is None:
            return HdaTarget(header=header(t_ns), valid=False)
        r = self.hda.measure(pose)
        if r.valid:
            detail = {
                "divert_index": r.divert_index,
                "r_target_l_m": [float(x) for x in r.r_target_L_m],
                "altitude_m": r.trigger_altitude_m,
            }
            self._events.append(
                Event(
                    header=header(t_ns),
                    source=self.ctx.name,
                    kind="hda",
                    detail_json=json.dumps(detail, sort_keys=True),
                )
            )
            if r.note:
                self._events.append(
                    Event(
                        header=header(t_ns),
                        source=self.ctx.name,
                        kind="fault",
                        detail_json=json.dumps({"sensor": "hda", "note": r.note}),
                    )
                )
        return HdaTarget(
            header=header(t_ns),
            valid=r.valid,
            divert_index=r.divert_index,
            r_target_l_m=r.r_target_L_m,
            trigger_altitude_m=r.trigger_altitude_m,
        )

    def _alt_msg(self, t_ns, model, kind, o):
        if model is None or self._truth is None:
            return Altimeter(header=header(t_ns), kind=kind, valid=False)
        out = self.fixed.out
        return Altimeter(
            header=header(t_ns),
            kind=kind,
            valid=bool(out[o] > 0.0),
            range_m=float(out[o + 1]),
            sigma_m=float(out[o + 2]),
            boresight_b=model.boresight_B,
        )

    def _ralt_msg(self, t_ns):
        return self._alt_msg(t_ns, self.ralt, Altimeter.RADAR, O_RALT)

    def _lalt_msg(self, t_ns):
        return self._alt_msg(t_ns, self.lalt, Altimeter.LASER, O_LALT)

    def _doppler_msg(self, t_ns):
        if self.doppler is None or self._truth is None:
            return DopplerRadar(header=header(t_ns), valid=False)
        f, nb = self.fixed, self.doppler.beams_B.shape[0]
        return DopplerRadar(
            header=header(t_ns),
            valid=bool(f.res[R_DOP] >= self.doppler.p.min_beams),
            v_beam_mps=f.out[O_DOP : O_DOP + nb].copy(),
            beam_valid=f.dop_ok.tolist(),
            beam_dir_b=self.doppler.beams_B.ravel(),
            sigma_mps=self.doppler.p.sigma_mps,
        )

    def _lcns_msg(self, t_ns):
        pose = self.pose()
        if self.lcns is None or pose is None:
            return LcnsMeasurement(header=header(t_ns), valid=False)
        r = self.lcns.measure(pose)
        return LcnsMeasurement(
            header=header(t_ns),
            valid=r.valid,
            n=int(r.range_m.size),
            range_m=r.range_m,
            range_rate_mps=r.range_rate_mps,
            r_sat_i_m=r.r_sat_I_m.ravel(),
            v_sat_i_mps=r.v_sat_I_mps.ravel(),
            sigma_range_m=r.sigma_range_m,
            sigma_range_rate_mps=r.sigma_range_rate_mps,
        )
