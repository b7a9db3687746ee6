#!/usr/bin/env python3
"""A candidate vision node for atlas: craters found in the crater camera's images, as an outside team would write it.

It plays the optional ``vis`` role of a run by the atlas lockstep protocol
(atlas_msgs/LOCKSTEP.md): it subscribes to the crater camera's image and pinhole
(``/atlas/sen/crater_camera/image``, ``camera_info``) and to the GNC telemetry (its pose
prior), and publishes ``/atlas/sen/craters`` (atlas_msgs/CraterBearings) in place of the SEN
module's performance model. Imports: rclpy, atlas_msgs and the ROS message packages, numpy,
OpenCV (cv2), the standard library, and of atlas only ``atlas_sen.crater_catalogue``: the
on-board crater map, as a real vision system carries its map (``run_catalogue`` builds the
run's catalogue from the seed, the SEN module's name and the catalogue figures of the vehicle
data; the node uses the catalogue positions and diameters, never the true centres).

At each image (1 Hz):

1. pose prior: the latest GNC telemetry (``r_bi_i_est_m``, ``v_bi_i_est_mps``, ``q_ib_est``,
   from the GNC's step before this instant: the GNC runs after the vision node in the
   instant), propagated to the image epoch (position by velocity and two-body gravity,
   attitude held); before the first telemetry, the initial state of the vehicle data; the
   camera pose in M from it and the crater camera's mount (``sensors.absnav``);
2. detection: a shadow is a blob darker than DARK_FRACTION of the local background (median
   of BACKGROUND_PX), a lit wall a blob brighter than it by BRIGHT_DN; a crater is a shadow
   paired with a lit wall on its anti-Sun side (the Sun's direction in the image from the
   run's Sun ``sensors.camera.sun_dir_M`` and the prior attitude). Its centre is the middle of
   the pair's extent along and across the Sun's direction, its diameter the larger extent;
3. matching: the catalogue craters in the footprint (diameter between MIN_DIAMETER_PX and
   MAX_DIAMETER_PX, emission angle below the sensor's maximum) projected from the prior;
   the image offset with the most detections that agree within VOTE_TOL_PX (pairs of a
   detection and a prediction of similar size within the prior's 4-sigma position error),
   then a similarity transform fitted to the matches and the matches taken again within
   MATCH_GATE_PX (twice);
4. output: the matched craters (at most the sensor's ``max_craters``, the largest), unit
   lines of sight in C from the detected centres and the pinhole of the CameraInfo, the
   catalogue positions in M, sigma = sqrt(SIGMA0_PX^2 + (SIGMA_FRAC D_px)^2) / f, valid with
   at least ``min_craters`` and within the sensor's altitude range.

Limitations: a simple detector (no ellipse fit, no sub-pixel edge model), so its centres
carry a bias that grows with the crater's size and the Sun's elevation; a similarity
transform for the prior's error (no full pose solve); no use of the VO camera. The figures
(SIGMA0_PX, SIGMA_FRAC) were measured against the truth of a run (examples/vision_node/README.md).

Run it in a run (hybrid: the built-in modules composed, this node through the lockstep):

    ./atlas run scenarios/vision_candidate.yaml --mode composed

Conventions: quaternions scalar-first [w, x, y, z]; q_XY rotates vectors from Y into X; frames
I (Moon-centred inertial), M (Moon-fixed), B (body), C (camera: +z boresight, +x image columns,
+y image rows); pixel coordinates as OpenCV's and ROS's (pixel centres on integers).
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from collections import deque

import cv2
import numpy as np
import rclpy
from ament_index_python.packages import get_package_share_directory
from atlas_msgs.msg import CraterBearings, Done, GncTelemetry, Register, Step
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, Image

from atlas_sen.crater_catalogue import run_catalogue

PROTOCOL = "atlas-lockstep/1"
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_ALL,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
T_IMAGE = "/atlas/sen/crater_camera/image"
T_INFO = "/atlas/sen/crater_camera/camera_info"
T_TEL = "/atlas/gnc/telemetry"
T_CRATERS = "/atlas/sen/craters"
EVENTS = "/atlas/events"
INPUTS = {
    T_IMAGE: ("sensor_msgs/msg/Image", Image),
    T_INFO: ("sensor_msgs/msg/CameraInfo", CameraInfo),
    T_TEL: ("atlas_msgs/msg/GncTelemetry", GncTelemetry),
}
OUTPUTS = {T_CRATERS: ("atlas_msgs/msg/CraterBearings", CraterBearings)}

# The detector's and matcher's own figures
BACKGROUND_PX = 31  # side of the median window of the local background [px]
DARK_FRACTION = 0.6  # a shadow pixel is darker than this fraction of the background [-]
BRIGHT_DN = 20.0  # a lit-wall pixel is brighter than the background by this [DN]
MIN_BLOB_PX = 2  # smallest shadow blob [px^2]
MIN_DIAMETER_PX = 5.0  # smallest crater detected and predicted [px]
MAX_DIAMETER_PX = 100.0  # largest [px]
SIZE_RATIO_MAX = 1.8  # a detection and a prediction of similar size: diameters within this ratio [-]
VOTE_TOL_PX = 2.0  # offsets that agree [px]
MATCH_GATE_PX = 2.0  # a match after the fit [px]
SEARCH_MIN_PX = 8.0  # the offset search radius is at least this [px] (plus the prior's 4 sigma)
SIGMA0_PX = 0.45  # bearing noise: the centre's error per axis, constant part [px]
SIGMA_FRAC = 0.01  # and the part that grows with the diameter [-]


def load_vehicle_data():
    """The run's interface control data (a JSON file named by ATLAS_VEHICLE_DATA, docs/ICD.md)."""
    path = os.environ.get("ATLAS_VEHICLE_DATA")
    if not path or not os.path.exists(path):
        raise SystemExit(f"vision_node: ATLAS_VEHICLE_DATA does not name a file ({path!r})")
    with open(path) as fh:
        data = json.load(fh)
    if data.get("format") != "atlas-icd/1":
        raise SystemExit(f"vision_node: {path}: format {data.get('format')!r}, expected 'atlas-icd/1'")
    return data


# ---------------------------------------------------------------------------- geometry
def dcm(q):
    """C_XY of q_XY (v_X = C_XY v_Y)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_of_dcm(C):
    """q_XY of C_XY (Shepperd's method), scalar part >= 0."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    i = int(np.argmax([tr, C[0, 0], C[1, 1], C[2, 2]]))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        q = [w, (C[2, 1] - C[1, 2]) * f, (C[0, 2] - C[2, 0]) * f, (C[1, 0] - C[0, 1]) * f]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2.0 * C[0, 0] - tr)
        f = 0.25 / x
        q = [(C[2, 1] - C[1, 2]) * f, x, (C[0, 1] + C[1, 0]) * f, (C[0, 2] + C[2, 0]) * f]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2.0 * C[1, 1] - tr)
        f = 0.25 / y
        q = [(C[0, 2] - C[2, 0]) * f, (C[0, 1] + C[1, 0]) * f, y, (C[1, 2] + C[2, 1]) * f]
    else:
        z = 0.5 * math.sqrt(1.0 + 2.0 * C[2, 2] - tr)
        f = 0.25 / z
        q = [(C[1, 0] - C[0, 1]) * f, (C[0, 2] + C[2, 0]) * f, (C[1, 2] + C[2, 1]) * f, z]
    q = np.array(q)
    return q / np.linalg.norm(q) * (1.0 if q[0] >= 0 else -1.0)


def mount_dcm(boresight_b, right_b):
    """C_BC of a sensor frame with +z = boresight_b and +x = right_b orthogonalised (the ICD's frame rule)."""
    z = np.asarray(boresight_b, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(right_b, float)
    x = x - (x @ z) * z
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def C_MI(omega_radps, t_s):
    """Inertial I to Moon-fixed M at sim time t (I = M at t = 0, M turns about +z_I)."""
    c, s = math.cos(omega_radps * t_s), math.sin(omega_radps * t_s)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def ray_sphere(o, d, R):
    """Distance along the unit rays d (n, 3) from o (3,) to the sphere of radius R (nan: a miss)."""
    b = d @ o
    disc = b * b - (o @ o - R * R)
    t = -b - np.sqrt(np.maximum(disc, 0.0))
    return np.where((disc >= 0.0) & (t > 0.0), t, np.nan)


# ---------------------------------------------------------------------------- detection
def sun_in_image(sun_C, xy):
    """Unit image directions (n, 2) toward the Sun at the normalised image points xy (n, 2): the
    displacement of a ground point moved toward the Sun, (s_x - x s_z, s_y - y s_z)."""
    d = np.column_stack([sun_C[0] - xy[:, 0] * sun_C[2], sun_C[1] - xy[:, 1] * sun_C[2]])
    return d / np.maximum(np.linalg.norm(d, axis=1), 1e-12)[:, None]


def _blob_pixels(labels, n, stats):
    """Pixel coordinates (x, y) of every blob 1..n-1 of a label image, as a list of (k, 2) arrays."""
    ys, xs = np.nonzero(labels)
    lab = labels[ys, xs]
    order = np.argsort(lab, kind="stable")
    pts = np.column_stack([xs[order], ys[order]]).astype(float)
    counts = stats[1:n, cv2.CC_STAT_AREA]
    return np.split(pts, np.cumsum(counts)[:-1]) if n > 1 else []


def detect(img, K, sun_C):
    """Craters of a mono8 image: centres (n, 2) [px] and diameters (n,) [px].

    A shadow blob paired with the nearest lit-wall blob on its anti-Sun side (along the Sun's
    image direction within 1 + its radius across it, within 3 radii + 2 px); each lit blob
    pairs once, the largest shadows first. K: the 3x3 pinhole; sun_C: unit Sun direction in C.
    """
    bg = cv2.medianBlur(img, BACKGROUND_PX).astype(np.float32)
    im = img.astype(np.float32)
    dark = (im < DARK_FRACTION * bg).astype(np.uint8)
    bright = (im > bg + BRIGHT_DN).astype(np.uint8)
    nd, lab_d, st_d, cen_d = cv2.connectedComponentsWithStats(dark, connectivity=8)
    nb, lab_b, st_b, cen_b = cv2.connectedComponentsWithStats(bright, connectivity=8)
    if nd < 2 or nb < 2:
        return np.zeros((0, 2)), np.zeros(0)
    pix_d, pix_b = _blob_pixels(lab_d, nd, st_d), _blob_pixels(lab_b, nb, st_b)
    cen_d, cen_b = cen_d[1:], cen_b[1:]
    area_d = st_d[1:, cv2.CC_STAT_AREA].astype(float)
    f, c = np.array([K[0, 0], K[1, 1]]), np.array([K[0, 2], K[1, 2]])
    s_img = sun_in_image(sun_C, (cen_d - c) / f)
    pairs = []
    for i in np.argsort(-area_d, kind="stable"):
        if area_d[i] < MIN_BLOB_PX:
            continue
        r = math.sqrt(area_d[i] / math.pi)
        w = cen_b - cen_d[i]
        along = w @ s_img[i]
        across = np.abs(w[:, 0] * s_img[i, 1] - w[:, 1] * s_img[i, 0])
        ok = (along < -0.3) & (-along < 3.0 * r + 2.0) & (across < 1.0 + r)
        for j in np.flatnonzero(ok)[np.argsort(np.hypot(along[ok], across[ok]), kind="stable")]:
            pairs.append((i, int(j)))
            break
    centres, diameters, used = [], [], set()
    for i, j in pairs:
        if j in used:
            continue
        used.add(j)
        pts = np.vstack([pix_d[i], pix_b[j]])
        s = s_img[i]
        t = np.array([-s[1], s[0]])
        a, b = pts @ s, pts @ t
        d = max(a.max() - a.min(), b.max() - b.min()) + 1.0
        if not MIN_DIAMETER_PX <= d <= MAX_DIAMETER_PX:
            continue
        centres.append(0.5 * (a.max() + a.min()) * s + 0.5 * (b.max() + b.min()) * t)
        diameters.append(d)
    return np.array(centres).reshape(-1, 2), np.array(diameters)


# ---------------------------------------------------------------------------- matching
def best_offset(det, d_det, pred, d_pred, search_px):
    """The image offset (2,) that most detections agree on (pred + offset ~ det), with its
    number of supporting detections; (None, 0) without a candidate pair."""
    diff = det[:, None, :] - pred[None, :, :]
    ratio = d_det[:, None] / d_pred[None, :]
    ok = (np.hypot(diff[..., 0], diff[..., 1]) < search_px) & (ratio < SIZE_RATIO_MAX) & (ratio > 1 / SIZE_RATIO_MAX)
    ii, jj = np.nonzero(ok)
    if ii.size == 0:
        return None, 0
    off = diff[ii, jj]
    if off.shape[0] > 4000:  # the nearest pairs
        keep = np.argsort(np.hypot(off[:, 0], off[:, 1]), kind="stable")[:4000]
        ii, off = ii[keep], off[keep]
    close = np.hypot(*(off[:, None, :] - off[None, :, :]).transpose(2, 0, 1)) < VOTE_TOL_PX
    support = np.array([np.unique(ii[row]).size for row in close])
    k = int(np.argmax(support))
    return off[close[k]].mean(axis=0), int(support[k])


def match(det, pred, gate_px):
    """Mutual nearest neighbours within gate_px: (detection index, prediction index) pairs."""
    if det.shape[0] == 0 or pred.shape[0] == 0:
        return np.zeros((0, 2), dtype=int)
    dist = np.hypot(*(det[:, None, :] - pred[None, :, :]).transpose(2, 0, 1))
    j_of_i = np.argmin(dist, axis=1)
    i_of_j = np.argmin(dist, axis=0)
    pairs = [(i, j) for i, j in enumerate(j_of_i) if i_of_j[j] == i and dist[i, j] < gate_px]
    return np.array(pairs, dtype=int).reshape(-1, 2)


def fit_similarity(src, dst):
    """Least-squares similarity dst ~ A src + b (A = [[a, -b], [b, a]]): the function that applies it."""
    n = src.shape[0]
    M = np.zeros((2 * n, 4))
    M[0::2] = np.column_stack([src[:, 0], -src[:, 1], np.ones(n), np.zeros(n)])
    M[1::2] = np.column_stack([src[:, 1], src[:, 0], np.zeros(n), np.ones(n)])
    p, *_ = np.linalg.lstsq(M, dst.reshape(-1), rcond=None)
    a, b, tx, ty = p
    A = np.array([[a, -b], [b, a]])
    return lambda x: x @ A.T + np.array([tx, ty])


# ---------------------------------------------------------------------------- the core
class VisionCore:
    """Crater measurements of the crater camera's images against the on-board map; no ROS.

    ``telemetry(t_ns, r_I, v_I, q_IB, sigma_pos_m)`` takes the GNC's estimate; ``measure(t_ns,
    image, K)`` returns the CraterBearings fields of the image and keeps ``stats``.
    """

    def __init__(self, icd: dict, seed: int):
        absnav, cam = icd["sensors"]["absnav"], icd["sensors"]["camera"]
        site, moon = icd["site"], icd["moon"]
        self.C_BC = mount_dcm(absnav["boresight_b"], absnav["right_b"])
        self.q_BC = quat_of_dcm(self.C_BC)
        self.r_CB_B = np.asarray(absnav["position_b_m"], float)
        self.alt_range = (float(absnav["min_altitude_m"]), float(absnav["max_altitude_m"]))
        self.min_craters, self.max_craters = int(absnav["min_craters"]), int(absnav["max_craters"])
        self.cos_emax = math.cos(math.radians(absnav["max_emission_deg"]))
        self.sun_M = np.asarray(cam["sun_dir_M"], float)
        self.omega = float(moon["omega_radps"])
        self.mu = float(moon["mu_m3ps2"])
        self.R = float(site["radius_m"])  # the catalogue's sphere: the site's radius
        sen = next(name for name, m in icd["interface"].items() if m["role"] == "sen")
        self.catalogue = run_catalogue(
            absnav["catalogue"], seed, sen, site["lat_deg"], site["lon_deg"], site["height_m"]
        )
        ini = icd["initial_state"]
        self.prior = (0, np.array(ini["r_BI_I_m"]), np.array(ini["v_BI_I_mps"]), np.array(ini["q_IB"]), 200.0)
        # per run: images, valid fixes, detections, catalogue craters predicted in view, matches (all, and published)
        self.stats = {"images": 0, "valid": 0, "detected": 0, "predicted": 0, "matched": 0, "published": 0}

    def telemetry(self, t_ns, r_I, v_I, q_IB, sigma_pos_m):
        self.prior = (int(t_ns), np.asarray(r_I, float), np.asarray(v_I, float), np.asarray(q_IB, float), sigma_pos_m)

    def camera_pose(self, t_ns):
        """(r_CM_M (3,), C_MC (3x3), sigma of the prior position [m]) at t from the prior."""
        t0, r, v, q, sig = self.prior
        dt = (t_ns - t0) * 1e-9
        g = -self.mu * r / np.linalg.norm(r) ** 3
        r_t = r + v * dt + 0.5 * g * dt * dt
        C_IB = dcm(q)
        C = C_MI(self.omega, t_ns * 1e-9)
        return C @ (r_t + C_IB @ self.r_CB_B), C @ C_IB @ self.C_BC, sig

    def predict(self, r_C, C_MC, K, N):
        """Catalogue craters seen from the camera pose: pixel centres (m, 2), diameters (m,) [px],
        catalogue positions (m, 3) in M; and the boresight's ground range [m] (nan: none)."""
        f = K[0, 0]
        h = float(np.linalg.norm(r_C)) - self.R
        up = r_C / np.linalg.norm(r_C)
        edge = (np.array([[0, 0], [N, 0], [N, N], [0, N], [0.5 * N, 0.5 * N]]) - 0.5 - K[[0, 1], [2, 2]]) / f
        rays = np.column_stack([edge, np.ones(5)])
        rays = (rays / np.linalg.norm(rays, axis=1)[:, None]) @ C_MC.T
        t = ray_sphere(r_C, rays, self.R)
        if np.isnan(t[:4]).any():
            cap = math.acos(self.R / np.linalg.norm(r_C))
        else:
            hits = r_C + t[:4, None] * rays[:4]
            cap = float(np.max(np.arccos(np.clip(hits @ up / self.R, -1.0, 1.0))))
        d_min = MIN_DIAMETER_PX * h / f
        d_max = MAX_DIAMETER_PX * float(np.nanmax(t)) / f if np.isfinite(t).any() else d_min
        _, D, r_cat = self.catalogue.query(up, 1.1 * cap + 1e-5, d_min, d_max)  # the map: diameters, positions
        q = r_cat - r_C
        xyz = q @ C_MC
        rng = np.linalg.norm(q, axis=1)
        z = np.maximum(xyz[:, 2], 1e-9)
        uv = np.column_stack([K[0, 0] * xyz[:, 0] / z + K[0, 2], K[1, 1] * xyz[:, 1] / z + K[1, 2]])
        dpx = D * f / rng
        cos_e = -np.einsum("ij,ij->i", q, r_cat) / (rng * np.linalg.norm(r_cat, axis=1))
        inside = (uv > -0.5 + 0.5 * dpx[:, None]) & (uv < N - 0.5 - 0.5 * dpx[:, None])
        ok = (xyz[:, 2] > 0) & inside.all(axis=1) & (cos_e >= self.cos_emax)
        ok &= (dpx >= MIN_DIAMETER_PX) & (dpx <= MAX_DIAMETER_PX)
        return uv[ok], dpx[ok], r_cat[ok], float(t[4])

    def measure(self, t_ns, image, K):
        """The CraterBearings fields (dict) of the image taken at t_ns; K the 3x3 pinhole."""
        N = image.shape[0]
        r_C, C_MC, sig = self.camera_pose(t_ns)
        f = K[0, 0]
        h = float(np.linalg.norm(r_C)) - self.R
        out = {"valid": False, "n": 0, "gsd_m": h / f, "los": np.zeros((0, 3)), "cat": np.zeros((0, 3)), "sig": []}
        self.stats["images"] += 1
        if not self.alt_range[0] <= h <= self.alt_range[1]:
            return out
        pred, d_pred, r_cat, d_bore = self.predict(r_C, C_MC, K, N)
        out["gsd_m"] = (d_bore if math.isfinite(d_bore) else h) / f
        det, d_det = detect(image, K, C_MC.T @ self.sun_M)
        self.stats["detected"] += det.shape[0]
        self.stats["predicted"] += pred.shape[0]
        if det.shape[0] < self.min_craters or pred.shape[0] < self.min_craters:
            return out
        search = SEARCH_MIN_PX + 4.0 * sig / out["gsd_m"]
        off, support = best_offset(det, d_det, pred, d_pred, search)
        if off is None or support < self.min_craters:
            return out
        moved = pred + off
        pairs = match(det, moved, VOTE_TOL_PX)
        for _ in range(2):
            if pairs.shape[0] < 3:
                break
            to_image = fit_similarity(pred[pairs[:, 1]], det[pairs[:, 0]])
            moved = to_image(pred)
            pairs = match(det, moved, MATCH_GATE_PX)
        self.stats["matched"] += pairs.shape[0]
        if pairs.shape[0] < self.min_craters:
            return out
        pairs = pairs[np.argsort(-d_det[pairs[:, 0]], kind="stable")[: self.max_craters]]
        pairs = pairs[np.argsort(pairs[:, 0], kind="stable")]
        uv, dpx = det[pairs[:, 0]], d_det[pairs[:, 0]]
        xy = (uv - K[[0, 1], [2, 2]]) / np.array([K[0, 0], K[1, 1]])
        los = np.column_stack([xy, np.ones(len(xy))])
        out.update(
            valid=True,
            n=int(len(pairs)),
            los=los / np.linalg.norm(los, axis=1)[:, None],
            cat=r_cat[pairs[:, 1]],
            sig=(np.sqrt(SIGMA0_PX**2 + (SIGMA_FRAC * dpx) ** 2) / f).tolist(),
        )
        self.stats["valid"] += 1
        self.stats["published"] += out["n"]
        return out


# ---------------------------------------------------------------------------- the node
def type_hash(type_name):
    pkg, _, name = type_name.split("/")
    with open(os.path.join(get_package_share_directory(pkg), "msg", name + ".json")) as fh:
        return json.load(fh)["type_hashes"][0]["hash_string"]


def stamp(t_ns):
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


class VisionNode:
    def __init__(self):
        self.module = os.environ.get("ATLAS_MODULE", "vis")
        icd = load_vehicle_data()
        seed = int(os.environ.get("ATLAS_SEED", "1"))
        self.core = VisionCore(icd, seed)
        cv2.setNumThreads(1)  # one thread: the run's other processes share the machine
        self.node = rclpy.create_node(f"vision_{self.module}")
        n = self.node
        mine = icd["interface"][self.module]
        self.inputs = [i["topic"] for i in mine["inputs"] if i["topic"] in INPUTS]
        self.outputs = [o["topic"] for o in mine["outputs"] if o["topic"] in OUTPUTS]
        self.pubs = {tp: n.create_publisher(OUTPUTS[tp][1], tp, QOS) for tp in self.outputs}
        self.pub_done = n.create_publisher(Done, "/atlas/lockstep/done", QOS)
        self.pub_reg = n.create_publisher(Register, "/atlas/lockstep/register", QOS)
        self.fifo = {tp: deque() for tp in self.inputs}
        self.received = {tp: 0 for tp in self.inputs}
        self.delivered = {tp: 0 for tp in self.inputs}
        self.published = {tp: 0 for tp in (*self.outputs, EVENTS)}
        self.subs = [n.create_subscription(INPUTS[tp][1], tp, self._receiver(tp), QOS) for tp in self.inputs]
        self.sub_step = n.create_subscription(Step, "/atlas/lockstep/step", self.on_step, QOS)
        self.expect = json.loads(os.environ.get("ATLAS_EXPECT_SUBSCRIBERS", "{}"))
        self.reg = Register(
            module=self.module,
            protocol=PROTOCOL,
            pid=os.getpid(),
            pub_topics=list(self.outputs),
            pub_types=[OUTPUTS[t][0] for t in self.outputs],
            pub_type_hashes=[type_hash(OUTPUTS[t][0]) for t in self.outputs],
            sub_topics=list(self.inputs),
            sub_types=[INPUTS[t][0] for t in self.inputs],
            sub_type_hashes=[type_hash(INPUTS[t][0]) for t in self.inputs],
        )
        self.K = None
        self.pending = deque()  # Steps not yet run: the master may send the next one early
        self.stepped = False
        self.exit = False
        n.create_timer(0.2, self.register)

    def register(self):
        if self.stepped:
            return
        pubs = {**self.pubs, "/atlas/lockstep/done": self.pub_done}
        if all(pubs[t].get_subscription_count() >= c for t, c in self.expect.items() if t in pubs) and all(
            s.get_publisher_count() >= 1 for s in (*self.subs, self.sub_step)
        ):
            self.pub_reg.publish(self.reg)

    def _receiver(self, topic):
        def cb(msg):
            self.fifo[topic].append(msg)
            self.received[topic] += 1
            self.try_step()

        return cb

    def on_step(self, msg):
        self.stepped = True
        if msg.shutdown:
            self.exit = True
            self.pending.clear()
            return
        for item in msg.items:
            if item.module == self.module:
                self.pending.append((msg.t_ns, msg.index, item))
                self.try_step()

    def try_step(self):
        """Run the queued steps in order, as far as their due inputs have arrived."""
        while self.pending and not self.exit:
            t_ns, index, item = self.pending[0]
            need = dict(zip(item.input_topics, [int(c) for c in item.input_counts]))
            if any(self.received.get(tp, 0) < c for tp, c in need.items()):
                return  # wait for the due inputs
            self.pending.popleft()
            self.run_step(t_ns, index, item, need)

    def run_step(self, t_ns, index, item, need):
        t0 = time.perf_counter_ns()
        error = ""
        try:
            inbox = {}
            for tp, c in need.items():
                k = c - self.delivered.get(tp, 0)
                inbox[tp] = [self.fifo[tp].popleft() for _ in range(max(k, 0))]
                self.delivered[tp] = max(c, self.delivered.get(tp, 0))
            for m in inbox.get(T_INFO, ()):
                self.K = np.asarray(m.k, float).reshape(3, 3)
            for m in inbox.get(T_TEL, ()):
                cov = np.asarray(m.cov_diag, float)
                sig = math.sqrt(float(cov[:3].max())) if cov.size >= 3 else 200.0
                self.core.telemetry(stamp_ns(m.header), m.r_bi_i_est_m, m.v_bi_i_est_mps, m.q_ib_est, sig)
            images = inbox.get(T_IMAGE, ())
            for tp in sorted(item.due_outputs):
                self.pubs[tp].publish(self.craters(t_ns, images[-1] if images else None))
                self.published[tp] += 1
        except Exception as exc:  # noqa: BLE001 - reported to the master, which aborts the run
            error = f"{type(exc).__name__}: {exc}"
        topics = sorted(self.published)
        done = Done(
            module=self.module,
            index=index,
            t_ns=t_ns,
            compute_ns=time.perf_counter_ns() - t0,
            output_topics=topics,
            published_counts=[self.published[t] for t in topics],
            error=error,
        )
        done.header.stamp = stamp(t_ns)
        self.pub_done.publish(done)

    def craters(self, t_ns, image_msg):
        """The CraterBearings of the instant (invalid without an image of this instant)."""
        msg = CraterBearings(q_bc=self.core.q_BC.tolist(), r_cb_b_m=self.core.r_CB_B.tolist())
        msg.header.stamp = stamp(t_ns)
        if image_msg is None or self.K is None or stamp_ns(image_msg.header) != t_ns:
            return msg
        if image_msg.encoding != "mono8" or image_msg.height != image_msg.width:
            raise ValueError(f"{T_IMAGE}: expected a square mono8 image, got {image_msg.encoding}")
        img = np.frombuffer(bytes(image_msg.data), np.uint8).reshape(image_msg.height, image_msg.step)
        m = self.core.measure(t_ns, np.ascontiguousarray(img[:, : image_msg.width]), self.K)
        msg.valid = bool(m["valid"])
        msg.n = int(m["n"])
        msg.gsd_m = float(m["gsd_m"])
        msg.los_c = m["los"].ravel().tolist()
        msg.r_crater_m_m = m["cat"].ravel().tolist()
        msg.sigma_rad = list(m["sig"])
        msg.false_match = [False] * msg.n  # a truth flag: not known on board
        return msg


def main():
    rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))
    vis = VisionNode()
    try:
        while rclpy.ok() and not vis.exit and not stop["now"]:
            rclpy.spin_once(vis.node, timeout_sec=0.2)
        from rclpy.duration import Duration

        deadline = time.monotonic() + 1.0  # LOCKSTEP.md 5: at most 1 s in all for the acknowledgements
        for pub in (*vis.pubs.values(), vis.pub_done):
            pub.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
    finally:
        s = vis.core.stats
        print(
            f"vision_node: {s['images']} images, {s['valid']} valid; detected {s['detected']}, "
            f"predicted {s['predicted']}, matched {s['matched']}, published {s['published']}",
            file=sys.stderr,
        )
        vis.node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
