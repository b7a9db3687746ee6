"""Figures of one run from its column arrays (atlas_sim.analysis.bagread.read_bag).

Purpose
    Navigation error statistics per phase, propellant per phase, peak slosh, peak tilt,
    divert results and per-module compute time per step; all pure functions of arrays.

Frames and assumptions
    Quaternions are scalar first, ``q_XY`` rotates vectors from Y into X (atlas_core.frames).
    The navigation error is estimate minus truth at equal header stamps. The covariance
    diagonal ``cov_diag`` of GncTelemetry is that of atlas_gnc's error state
    (atlas_gnc/navigation.py): dr and dv in the inertial frame I, dtheta in body axes B
    with ``q_true = q_est (x) [1, dtheta/2]``. The per-axis errors are therefore compared
    with their 3-sigma in those frames (position and velocity in I from r_bi_i / v_bi_i,
    attitude in B); the norms use the trace, which does not depend on the frame. A
    candidate GNC with another error-state layout gives a meaningless envelope but
    the same errors. For the site frame L (east, north, up) the position and velocity
    blocks are rotated, P_L = C_LI P_I C_LI^T with C_LI from the truth attitudes
    (q_LI = q_LB (x) q_IB*): exactly when the telemetry holds the full covariance
    (``cov``, GNC ``telemetry_full_cov``), else from the diagonal alone, as if the axes
    of I were uncorrelated (``sigma_l_source`` says which). The velocity error in L is
    that of the surface-relative velocity; its covariance is that of the inertial one
    (the Moon's rotation adds omega x dr, 2.7e-6 rad/s times the position error).
    Phases come from GncTelemetry.mode_name; without telemetry the run is one phase "all".
    Tilt is the angle between +x_B (the thrust axis, up when landed) and the site's up +z_L.
"""

from __future__ import annotations

import math

import numpy as np

from atlas_core import frames
from atlas_sim.events import describe

R_MOON_MEAN_M = 1737.4e3


# ---------------------------------------------------------------- quaternions (vectorised)
def _rows(q) -> np.ndarray:
    return np.ascontiguousarray(q, dtype=np.float64).reshape(-1, 4)


def miss_m(r_BL_L_m, target_L_m) -> float:
    """Horizontal distance [m] between the touchdown point and the target, both in the site frame L."""
    r, target = np.asarray(r_BL_L_m, float), np.asarray(target_L_m, float)
    return float(np.hypot(*(r[:2] - target[:2])))


def qmul_n(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton products of (n, 4) scalar-first quaternion arrays (atlas_core.frames.qmul_rows)."""
    return frames.qmul_rows(_rows(p), _rows(q))


def qconj_n(q: np.ndarray) -> np.ndarray:
    """Conjugates of (n, 4) quaternions (atlas_core.frames.qconj_rows)."""
    return frames.qconj_rows(_rows(q))


def rotvec_n(q: np.ndarray) -> np.ndarray:
    """Rotation vectors [rad] (n, 3) of (n, 4) unit quaternions (atlas_core.frames.rotvec_rows)."""
    return frames.rotvec_rows(_rows(q))


def dcm_n(q_xy: np.ndarray) -> np.ndarray:
    """Direction cosine matrices C_XY (n, 3, 3) of (n, 4) quaternions q_XY: v_X = C_XY v_Y."""
    w, x, y, z = _rows(q_xy).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def sigma_in_frame(c_li: np.ndarray, cov: np.ndarray | None, var_diag_i: np.ndarray) -> np.ndarray:
    """Per-axis 1-sigma (n, 3) in L of a 3 x 3 covariance block given in I.

    ``cov`` (n, 3, 3): the block itself, rotated exactly (diag of C P C^T); None: only its
    diagonal ``var_diag_i`` (n, 3) is known, rotated as if uncorrelated (C^2 var).
    """
    if cov is not None:
        var = np.einsum("nij,njk,nik->ni", c_li, cov, c_li)
    else:
        var = np.einsum("nij,nj->ni", c_li**2, var_diag_i)
    return np.sqrt(np.clip(var, 0.0, None))


def body_x_in_frame(q_xb: np.ndarray) -> np.ndarray:
    """+x_B expressed in frame X, (n, 3), from q_XB (n, 4): first column of the DCM."""
    w, x, y, z = q_xb.T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], axis=-1)


def tilt_deg(q_lb: np.ndarray) -> np.ndarray:
    """Angle [deg] between +x_B and +z_L, (n,)."""
    ux = body_x_in_frame(q_lb)
    return np.degrees(np.arccos(np.clip(ux[:, 2], -1.0, 1.0)))


# ---------------------------------------------------------------- trajectory
def downrange_m(r_bl_l_m: np.ndarray) -> np.ndarray:
    """Signed surface arc [m] from the site along the approach direction (negative uprange).

    The approach direction is the horizontal direction from the first position to the
    site; the arc uses the mean lunar radius (spherical Moon).
    """
    r = np.asarray(r_bl_l_m, float)
    if len(r) == 0:
        return np.zeros(0)
    h0 = -r[0, :2]
    n0 = np.linalg.norm(h0)
    u = h0 / n0 if n0 > 1e-6 else np.array([1.0, 0.0])
    along = r[:, :2] @ u
    return R_MOON_MEAN_M * np.arctan2(along, R_MOON_MEAN_M + r[:, 2])


def match_stamps(t_a: np.ndarray, t_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of the stamps common to two sorted-or-not int arrays."""
    _, ia, ib = np.intersect1d(t_a, t_b, assume_unique=False, return_indices=True)
    return ia, ib


def phase_segments(t_ns: np.ndarray, names: np.ndarray) -> list[tuple[str, int, int]]:
    """Contiguous phases (name, t_start_ns, t_end_ns) from a per-sample phase name."""
    if len(t_ns) == 0:
        return []
    change = np.flatnonzero(names[1:] != names[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(t_ns)]])
    segs = []
    for s, e in zip(starts, ends):
        t_end = int(t_ns[e]) if e < len(t_ns) else int(t_ns[-1])
        segs.append((str(names[s]), int(t_ns[s]), t_end))
    return segs


def phase_of(t_ns: np.ndarray, segments: list[tuple[str, int, int]]) -> np.ndarray:
    """Phase name of every stamp (the segment it falls in; 'all' with no segments)."""
    out = np.full(len(t_ns), "all", dtype=object)
    for name, t0, t1 in segments:
        out[(t_ns >= t0) & (t_ns <= t1)] = name
    return out


# ---------------------------------------------------------------- navigation error
def nav_errors(truth: dict, tel: dict) -> dict | None:
    """Estimate-minus-truth errors at equal stamps, with the 1-sigma of the covariance.

    Returns
    -------
    dict or None
        ``t_ns`` (m,), ``dr_i_m`` (m, 3) position error in I, ``dv_i_mps`` (m, 3) in I,
        ``dtheta_b_rad`` (m, 3) attitude error in B, ``dr_l_m`` (m, 3) position error in L,
        ``dv_l_mps`` (m, 3) surface-relative velocity error in L, ``sigma_r_m``,
        ``sigma_v_mps``, ``sigma_theta_rad`` (m, 3) per-axis 1-sigma (I, I, B; NaN when the
        telemetry has no covariance), ``sigma_r_l_m``, ``sigma_v_l_mps`` (m, 3) the same in L,
        ``sigma_l_source`` ("covariance", "diagonal" or None) and ``phase`` (m,) names; None
        without both topics.
    """
    if not truth or not tel or "t_ns" not in tel or len(tel["t_ns"]) == 0:
        return None
    it, ie = match_stamps(truth["t_ns"], tel["t_ns"])
    if len(it) == 0:
        return None
    out = {"t_ns": truth["t_ns"][it]}
    nan3 = np.full((len(it), 3), np.nan)

    def diff(est, tru):
        if est in tel and tru in truth and tel[est].ndim == 2:
            return tel[est][ie] - truth[tru][it]
        return nan3.copy()

    out["dr_i_m"] = diff("r_bi_i_est_m", "r_bi_i_m")
    out["dv_i_mps"] = diff("v_bi_i_est_mps", "v_bi_i_mps")
    out["dr_l_m"] = diff("r_bl_l_est_m", "r_bl_l_m")
    out["dv_l_mps"] = diff("v_bl_l_est_mps", "v_bl_l_mps")
    if "q_ib_est" in tel and "q_ib" in truth:
        out["dtheta_b_rad"] = rotvec_n(qmul_n(qconj_n(tel["q_ib_est"][ie]), truth["q_ib"][it]))
    elif "q_lb_est" in tel and "q_lb" in truth:
        out["dtheta_b_rad"] = rotvec_n(qmul_n(qconj_n(tel["q_lb_est"][ie]), truth["q_lb"][it]))
    else:
        out["dtheta_b_rad"] = nan3.copy()
    cov = tel.get("cov_diag")
    if cov is not None and cov.ndim == 2 and cov.shape[1] >= 9:
        c = np.sqrt(np.clip(cov[ie, :9], 0.0, None))
        out["sigma_r_m"], out["sigma_v_mps"], out["sigma_theta_rad"] = c[:, 0:3], c[:, 3:6], c[:, 6:9]
    else:
        out["sigma_r_m"], out["sigma_v_mps"], out["sigma_theta_rad"] = nan3.copy(), nan3.copy(), nan3.copy()
    out.update(_sigma_l(truth, tel, it, ie, cov, nan3))
    names = tel.get("mode_name")
    out["phase"] = names[ie] if names is not None and len(names) else np.full(len(it), "all", dtype=object)
    return out


def _sigma_l(truth: dict, tel: dict, it: np.ndarray, ie: np.ndarray, cov_diag, nan3: np.ndarray) -> dict:
    """sigma_r_l_m, sigma_v_l_mps and sigma_l_source of nav_errors (see the module docstring)."""
    none = {"sigma_r_l_m": nan3.copy(), "sigma_v_l_mps": nan3.copy(), "sigma_l_source": None}
    if cov_diag is None or cov_diag.ndim != 2 or cov_diag.shape[1] < 9 or "q_lb" not in truth or "q_ib" not in truth:
        return none
    c_li = dcm_n(qmul_n(truth["q_lb"][it], qconj_n(truth["q_ib"][it])))
    full = tel.get("cov")
    n = cov_diag.shape[1]
    if full is not None and full.ndim == 2 and full.shape[1] == n * n and np.isfinite(full[ie]).all():
        p = full[ie].reshape(-1, n, n)
        return {
            "sigma_r_l_m": sigma_in_frame(c_li, p[:, 0:3, 0:3], None),
            "sigma_v_l_mps": sigma_in_frame(c_li, p[:, 3:6, 3:6], None),
            "sigma_l_source": "covariance",
        }
    var = np.clip(cov_diag[ie, :6], 0.0, None)
    return {
        "sigma_r_l_m": sigma_in_frame(c_li, None, var[:, 0:3]),
        "sigma_v_l_mps": sigma_in_frame(c_li, None, var[:, 3:6]),
        "sigma_l_source": "diagonal",
    }


def _stats(err: np.ndarray, sigma: np.ndarray) -> dict:
    """RMS, max of the norm and per-axis, and the fraction of samples inside 3-sigma."""
    norm = np.linalg.norm(err, axis=1)
    good = np.isfinite(norm)
    if not good.any():
        return {"n": 0}
    e, s, nrm = err[good], sigma[good], norm[good]
    d = {
        "n": int(good.sum()),
        "rms": float(np.sqrt(np.mean(nrm**2))),
        "max": float(nrm.max()),
        "mean_axis": e.mean(axis=0).tolist(),
        "std_axis": e.std(axis=0).tolist(),
        "max_abs_axis": np.abs(e).max(axis=0).tolist(),
        "final": float(nrm[-1]),
    }
    if np.isfinite(s).all():
        d["inside_3sigma_frac"] = inside_3sigma_frac(e, s)
        d["norm_3sigma_final"] = float(3.0 * np.sqrt(np.sum(s[-1] ** 2)))
    return d


def inside_3sigma_frac(err: np.ndarray, sigma: np.ndarray) -> float | None:
    """Fraction of the samples whose error is inside 3 sigma on every axis (combined:
    a sample counts when all three axes are), over the samples where error and sigma are
    finite; None without any. ``err``, ``sigma``: (m, 3), same unit."""
    good = np.all(np.isfinite(err), axis=1) & np.all(np.isfinite(sigma), axis=1)
    if not good.any():
        return None
    return float(np.mean(np.all(np.abs(err[good]) <= 3.0 * sigma[good], axis=1)))


def nav_error_stats(ne: dict | None) -> dict | None:
    """Navigation error statistics per phase and over the whole run.

    Position in m (frame I per axis), velocity in m/s (I), attitude in deg (B).
    """
    if ne is None:
        return None
    deg = math.degrees(1.0)
    phases = ["all"] + [p for p in dict.fromkeys(ne["phase"].tolist()) if p != "all"]
    out = {}
    for ph in phases:
        m = np.ones(len(ne["t_ns"]), bool) if ph == "all" else ne["phase"] == ph
        if not m.any():
            continue
        out[ph] = {
            "t_start_s": float(ne["t_ns"][m][0] / 1e9),
            "t_end_s": float(ne["t_ns"][m][-1] / 1e9),
            "position_m": _stats(ne["dr_i_m"][m], ne["sigma_r_m"][m]),
            "velocity_mps": _stats(ne["dv_i_mps"][m], ne["sigma_v_mps"][m]),
            "attitude_deg": _stats(ne["dtheta_b_rad"][m] * deg, ne["sigma_theta_rad"][m] * deg),
            "position_l_m": _stats(ne["dr_l_m"][m], np.full_like(ne["dr_l_m"][m], np.nan)),
        }
    return out


def filter_health(ne: dict | None, sensor_names, accepted, rejected) -> dict:
    """Filter health of one run: how often the navigation error stayed inside the filter's
    own 3-sigma, and how many measurements each sensor had accepted and rejected.

    Parameters
    ----------
    ne : dict or None
        ``nav_errors`` (errors and 1-sigma per axis at equal stamps); None: no figures.
    sensor_names : sequence of str
        GncTelemetry.sensor_names (a sensor without a name is ``sensor<i>``).
    accepted, rejected : sequence of int or None
        GncTelemetry.accepted / .rejected of the last telemetry (cumulative counts).

    Returns
    -------
    dict
        ``inside_3sigma``: {"position", "velocity", "attitude"}: fraction of the samples
        inside 3 sigma on all three axes (``inside_3sigma_frac``; position and velocity in
        I, attitude in B) or None, and ``samples``; ``sensors``: {name: {"accepted",
        "rejected", "rejected_frac"}} (rejected / (accepted + rejected), None when a
        sensor had no update).
    """
    ins = {"position": None, "velocity": None, "attitude": None, "samples": 0}
    if ne is not None:
        ins.update(
            position=inside_3sigma_frac(ne["dr_i_m"], ne["sigma_r_m"]),
            velocity=inside_3sigma_frac(ne["dv_i_mps"], ne["sigma_v_mps"]),
            attitude=inside_3sigma_frac(ne["dtheta_b_rad"], ne["sigma_theta_rad"]),
            samples=int(len(ne["t_ns"])),
        )
    acc = [int(x) for x in (accepted if accepted is not None else [])]
    rej = [int(x) for x in (rejected if rejected is not None else [])]
    names = list(sensor_names or [])
    sensors = {}
    for i in range(max(len(acc), len(rej))):
        a, r = (acc[i] if i < len(acc) else 0), (rej[i] if i < len(rej) else 0)
        name = str(names[i]) if i < len(names) and names[i] else f"sensor{i}"
        sensors[name] = {"accepted": a, "rejected": r, "rejected_frac": r / (a + r) if a + r else None}
    return {"inside_3sigma": ins, "sensors": sensors}


# ---------------------------------------------------------------- propellant, slosh, tilt
def propellant_per_phase(truth: dict, segments: list[tuple[str, int, int]]) -> dict:
    """Propellant drawn [kg] per phase (main tanks, RCS tank, total) from truth propellant_kg.

    The last tank entry is the RCS tank (TruthState.msg); the rest are main tanks.
    """
    if not truth or "propellant_kg" not in truth or len(truth["t_ns"]) == 0:
        return {}
    t, p = truth["t_ns"], np.nan_to_num(truth["propellant_kg"])
    if p.ndim == 1:
        p = p[:, None]
    segs = segments or [("all", int(t[0]), int(t[-1]))]
    out = {}
    for name, t0, t1 in segs:
        i0 = int(np.searchsorted(t, t0, side="left"))
        i1 = int(np.searchsorted(t, t1, side="right")) - 1
        i0, i1 = min(i0, len(t) - 1), max(min(i1, len(t) - 1), 0)
        d = p[i0] - p[i1]
        entry = {"t_start_s": t0 / 1e9, "t_end_s": t1 / 1e9, "total_kg": float(d.sum())}
        if p.shape[1] > 1:
            entry["main_kg"], entry["rcs_kg"] = float(d[:-1].sum()), float(d[-1])
        key = name
        k = 2
        while key in out:  # a phase entered twice (e.g. approach after a divert)
            key, k = f"{name}#{k}", k + 1
        out[key] = entry
    return out


def slosh_peak(truth: dict) -> dict | None:
    """Peak slosh displacement [m] per tank (norm of its 3 components) and overall."""
    x = truth.get("slosh_x_b_m") if truth else None
    if x is None or x.ndim != 2 or x.shape[1] < 3 or not np.isfinite(x).any():
        return None
    n = x.shape[1] // 3
    mag = np.linalg.norm(np.nan_to_num(x[:, : 3 * n]).reshape(len(x), n, 3), axis=2)
    i = int(np.argmax(mag.max(axis=1)))
    return {
        "peak_m": float(mag.max()),
        "t_peak_s": float(truth["t_ns"][i] / 1e9),
        "peak_per_tank_m": mag.max(axis=0).tolist(),
    }


def tilt_peak(truth: dict, phase: np.ndarray | None = None) -> dict | None:
    """Peak tilt [deg] over the run, per phase, and its value at the last sample."""
    if not truth or "q_lb" not in truth or len(truth["t_ns"]) == 0:
        return None
    tilt = tilt_deg(truth["q_lb"])
    i = int(np.argmax(tilt))
    out = {"peak_deg": float(tilt[i]), "t_peak_s": float(truth["t_ns"][i] / 1e9), "final_deg": float(tilt[-1])}
    if phase is not None:
        out["peak_per_phase_deg"] = {str(p): float(tilt[phase == p].max()) for p in dict.fromkeys(phase.tolist())}
    if "omega_bi_b_radps" in truth:
        rate = np.degrees(np.linalg.norm(truth["omega_bi_b_radps"], axis=1))
        out["peak_rate_dps"] = float(rate.max())
    return out


def divert_results(events: list[dict], hda: dict | None, tel: dict | None) -> dict:
    """HDA targets offered, diverts events, diverts executed, final target [m, in L]."""
    out = {"divert_events": [e for e in events if "divert" in e["kind"]]}
    if hda and len(hda.get("t_ns", [])):
        valid = hda.get("valid", np.ones(len(hda["t_ns"]), bool)).astype(bool)
        out["hda_targets"] = [
            {"t_s": float(t / 1e9), "divert_index": int(k), "r_target_l_m": list(map(float, r))}
            for t, k, r, v in zip(
                hda["t_ns"], hda.get("divert_index", np.zeros(len(valid))), hda["r_target_l_m"], valid
            )
            if v
        ]
    if tel and "diverts_done" in tel and len(tel["diverts_done"]):
        out["diverts_done"] = int(tel["diverts_done"][-1])
    if tel and "r_target_l_m" in tel and len(tel["r_target_l_m"]):
        tgt = tel["r_target_l_m"]
        out["final_target_l_m"] = tgt[-1].tolist()
        out["target_shift_m"] = float(np.hypot(*(tgt[-1, :2] - tgt[0, :2])))
    return out


OUTLIER_FACTOR = 10.0  # a step whose compute time is above this many medians is an outlier
OUTLIERS_NAMED = 5


def compute_stats(timing: dict | None) -> dict | None:
    """Per-module compute time per step [ms]: mean, p50 (median), p95, max, steps, total [s],
    and the outliers, the steps above ``OUTLIER_FACTOR`` times the median (the first steps of
    a run, a garbage collection, a loaded machine): their count, their share of the total,
    the mean without them and the largest ``OUTLIERS_NAMED`` by sim time and value."""
    if not timing:
        return None
    out = {}
    for name, d in timing.items():
        if not isinstance(d, dict):
            continue
        c = np.asarray(d.get("compute_ns", []), float) / 1e6
        if len(c) == 0:
            continue
        t = np.asarray(d.get("t_ns", []), float)
        t = t if len(t) == len(c) else np.full(len(c), np.nan)
        p50 = float(np.median(c))
        limit = OUTLIER_FACTOR * p50
        big = np.flatnonzero(c > limit)
        named = big[np.argsort(-c[big], kind="stable")][:OUTLIERS_NAMED]
        rest = np.delete(c, big)
        out[name] = {
            "steps": int(len(c)),
            "mean_ms": float(c.mean()),
            "p50_ms": p50,
            "p95_ms": float(np.percentile(c, 95)),
            "max_ms": float(c.max()),
            "total_s": float(c.sum() / 1e3),
            "outliers": {
                "threshold_ms": limit,
                "count": int(len(big)),
                "share_of_total": float(c[big].sum() / c.sum()) if c.sum() > 0 else 0.0,
                "mean_without_ms": float(rest.mean()) if len(rest) else None,
                "largest": [{"t_s": float(t[i] / 1e9), "ms": float(c[i])} for i in named],
            },
        }
    return out


def summary_figures(bag: dict, summary: dict | None) -> dict:
    """The run summary's figures: from summary.json when present, else rebuilt from the bag."""
    keys = (
        "outcome",
        "reason",
        "t_end_s",
        "mode",
        "seed",
        "scenario",
        "touchdown",
        "propellant_used_kg",
        "propellant_remaining_kg",
        "mass_end_kg",
        "nav_error",
        "diverts_done",
        "final_mode",
        "digest",
        "wall_s",
        "messages",
        "act_faults",
    )
    if summary:
        return {k: summary[k] for k in keys if k in summary}
    meta = bag.get("metadata", {})
    out = {
        "scenario": meta.get("atlas.scenario"),
        "seed": meta.get("atlas.seed"),
        "mode": meta.get("atlas.mode"),
        "messages": bag.get("counts", {}),
    }
    td = next((e for e in bag.get("events", []) if e["kind"] == "touchdown"), None)
    truth = bag["topics"].get("/atlas/dke/truth")
    if truth is not None and len(truth["t_ns"]):
        out["t_end_s"] = float(truth["t_ns"][-1] / 1e9)
        out["mass_end_kg"] = float(truth["mass_kg"][-1])
        if "propellant_kg" in truth:
            p = np.nan_to_num(truth["propellant_kg"])
            p = p[:, None] if p.ndim == 1 else p
            out["propellant_used_kg"] = float(p[0].sum() - p[-1].sum())
    if td is not None:
        d = td["detail"]
        out["outcome"] = d.get("outcome", "touchdown")
        out["touchdown"] = {
            k: d.get(k) for k in ("v_vertical_mps", "v_horizontal_mps", "tilt_deg", "rate_dps", "r_BL_L_m")
        }
        tel = bag["topics"].get("/atlas/gnc/telemetry")
        if d.get("r_BL_L_m") is not None and tel is not None and len(tel.get("r_target_l_m", ())):
            out["touchdown"]["miss_m"] = miss_m(d["r_BL_L_m"], tel["r_target_l_m"][-1])
    return out


def compute_metrics(bag: dict, timing: dict | None = None, summary: dict | None = None) -> tuple[dict, dict | None]:
    """Every figure of metrics.json, from a read bag (bagread.read_bag).

    Parameters
    ----------
    bag : dict
        ``bagread.read_bag`` result.
    timing : dict, optional
        RUN_DIR/timing.json (per-module compute time per step).
    summary : dict, optional
        RUN_DIR/summary.json; without it the summary figures are rebuilt from the bag.

    Returns
    -------
    (dict, dict or None)
        The metrics, and the navigation errors (``nav_errors``) for the plots.
    """
    T = bag["topics"]
    truth, tel = T.get("/atlas/dke/truth"), T.get("/atlas/gnc/telemetry")
    segments = phase_segments(tel["t_ns"], tel["mode_name"]) if tel and "mode_name" in tel else []
    ne = nav_errors(truth, tel)
    phase_truth = phase_of(truth["t_ns"], segments) if truth else None
    m = {
        "bag": bag.get("path"),
        "metadata": {
            k: v for k, v in bag.get("metadata", {}).items() if k not in ("atlas.scenario_yaml", "atlas.params_yaml")
        },
        "topics_present": sorted(T),
        "summary": summary_figures(bag, summary),
        "phases": [{"name": n, "t_start_s": a / 1e9, "t_end_s": b / 1e9} for n, a, b in segments],
        "nav_error": nav_error_stats(ne),
        "propellant_per_phase_kg": propellant_per_phase(truth, segments),
        "slosh": slosh_peak(truth),
        "tilt": tilt_peak(truth, phase_truth),
        "divert": divert_results(bag.get("events", []), T.get("/atlas/sen/hda"), tel),
        "compute_time_per_step": compute_stats(timing),
        "filter_health": _bag_filter_health(ne, bag),
        "events": [{**e, "text": describe(e["kind"], e["detail"])} for e in bag.get("events", [])[:100]],
    }
    me = T.get("/atlas/gnc/me_cmd")
    if me is not None and "throttle" in me:
        on = me["on"].astype(bool) if "on" in me else np.ones_like(me["throttle"], bool)
        thr = np.where(on, me["throttle"], 0.0)
        m["main_engine"] = {
            "burn_s_per_engine": (on.sum(axis=0) * _period_s(me["t_ns"])).tolist(),
            "mean_throttle_on": float(thr[on].mean()) if on.any() else 0.0,
        }
    act = T.get("/atlas/act/telemetry")
    if act is not None and "rcs_on_time_s" in act:
        m["rcs"] = {
            "total_on_time_s": float(np.nansum(act["rcs_on_time_s"])),
            "pulses": int(np.count_nonzero(act["rcs_on_time_s"] > 0)),
        }
    return m, ne


def _bag_filter_health(ne: dict | None, bag: dict) -> dict | None:
    """``filter_health`` of a read bag: the counts of its last telemetry (None without one)."""
    last = (bag.get("last_messages") or {}).get("/atlas/gnc/telemetry")
    if last is None and ne is None:
        return None
    get = (lambda f: getattr(last, f, None)) if last is not None else (lambda f: None)
    return filter_health(ne, get("sensor_names"), get("accepted"), get("rejected"))


def _period_s(t_ns: np.ndarray) -> float:
    return float(np.median(np.diff(t_ns)) / 1e9) if len(t_ns) > 1 else 0.0
