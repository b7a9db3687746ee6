"""Camera navigation errors: the image-based paths against the performance models, same run.

Purpose
    Where a run flew an image-based AbsNav or VO path (``absnav.source: image``,
    ``relnav.source: image``), SEN also published the performance model's measurement of
    the same epoch (``/atlas/sen/craters_model``, ``/atlas/sen/vo_model``). This module
    measures both against the truth of the bag and puts their statistics side by side:
    ``camera_nav(bag)`` -> {"craters": {"image": stats, "model": stats}, "vo": {...}},
    ``camera_nav_lines`` the text of ``./atlas analyze``, ``plot`` the figure.
Errors
    Crater bearing: the angle between a measured line of sight and the direction from the
    true camera position to the matched catalogue position (the map's own error included,
    as the filter sees it), in microradians and against the reported 1-sigma (per axis: a
    2-D error of sigma per axis has an RMS angle of sigma sqrt(2)). VO: the angle between
    the reported direction of motion and the true one, from the camera at the previous
    key-frame's epoch to the current camera, in the current camera frame.
    The true camera: r_CM_M = C_MI (r_BI_I + C_IB r_CB_B), C_MC = C_MI C_IB C_BC, with the
    mount (q_bc, r_cb_b_m) the message carries; truth at the measurement's stamp.
Limitations
    Only epochs with a truth sample at the same stamp (SEN measures at its step times).
"""

from __future__ import annotations

import numpy as np

from atlas_core.frames import C_IM, dcm
from atlas_core.interfaces import T_CRATERS, T_CRATERS_MODEL, T_TRUTH, T_VO, T_VO_MODEL

CRATER_FIELDS = ("valid", "n", "q_bc", "r_cb_b_m", "los_c", "r_crater_m_m", "sigma_rad", "false_match")
VO_FIELDS = ("valid", "tracking_lost", "t_prev_key_ns", "q_bc", "u_motion_c", "sigma_rad", "n_features")
PATHS = {"craters": (T_CRATERS, T_CRATERS_MODEL), "vo": (T_VO, T_VO_MODEL)}
TOPICS = {T_CRATERS: CRATER_FIELDS, T_CRATERS_MODEL: CRATER_FIELDS, T_VO: VO_FIELDS, T_VO_MODEL: VO_FIELDS}
MODEL_TOPICS = (T_CRATERS_MODEL, T_VO_MODEL)


def _camera(truth: dict, i: int, q_bc, r_cb_b) -> tuple[np.ndarray, np.ndarray]:
    """(r_CM_M_m, C_MC) of the true camera at truth sample i."""
    C_MI = C_IM(truth["t_ns"][i] * 1e-9).T
    C_IB = dcm(np.asarray(truth["q_ib"][i], float))
    r_C_I = np.asarray(truth["r_bi_i_m"][i], float) + C_IB @ np.asarray(r_cb_b, float)
    return C_MI @ r_C_I, C_MI @ C_IB @ dcm(np.asarray(q_bc, float))


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad] between the rows of a and b (unit or not), accurate for small angles."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return 2.0 * np.arctan2(np.linalg.norm(a - b, axis=-1), np.linalg.norm(a + b, axis=-1))


def crater_errors(truth: dict, msgs: dict) -> dict:
    """Per crater of every valid fix: t_s, error [rad], sigma [rad], false_match; per fix: n."""
    at = {int(t): i for i, t in enumerate(truth["t_ns"])}
    t_s, err, sig, false, n_fix = [], [], [], [], []
    for k, t in enumerate(msgs["t_ns"]):
        i = at.get(int(t))
        if i is None or not bool(msgs["valid"][k]):
            continue
        n = int(msgs["n"][k])
        r_C, C_MC = _camera(truth, i, msgs["q_bc"][k], msgs["r_cb_b_m"][k])
        los = np.asarray(msgs["los_c"][k][: 3 * n], float).reshape(n, 3)
        r_cat = np.asarray(msgs["r_crater_m_m"][k][: 3 * n], float).reshape(n, 3)
        err += list(_angle(los, (r_cat - r_C) @ C_MC))
        sig += list(np.asarray(msgs["sigma_rad"][k][:n], float))
        fm = msgs["false_match"][k]
        false += [bool(x) for x in (fm[:n] if np.ndim(fm) else [False] * n)]
        t_s += [t * 1e-9] * n
        n_fix.append(n)
    return {
        "t_s": np.asarray(t_s),
        "error_rad": np.asarray(err),
        "sigma_rad": np.asarray(sig),
        "false_match": np.asarray(false, dtype=bool),
        "n_per_fix": np.asarray(n_fix),
        "fixes": len(msgs["t_ns"]),
    }


def vo_lever_arm(bag: dict) -> np.ndarray:
    """The VO camera's position in B [m] (r_cb_b: the VO message carries only the mount's
    rotation), from the bag's parameters as run (the SEN role's relnav.position_b_m)."""
    import yaml

    from atlas_sen.params import RelNavParams

    try:
        mods = yaml.safe_load(bag.get("metadata", {}).get("atlas.params_yaml") or "") or {}
        for m in (mods.get("modules") or {}).values():
            pos = ((m.get("params") or {}).get("relnav") or {}).get("position_b_m")
            if pos is not None:
                return np.asarray(pos, float)
    except (yaml.YAMLError, AttributeError):
        pass
    return np.asarray(RelNavParams().position_b_m, float)


def vo_errors(truth: dict, msgs: dict, r_cb_b=(0.0, 0.0, 0.0)) -> dict:
    """Per valid VO result: t_s, error [rad] of the direction of motion, sigma [rad], features
    (``r_cb_b``: the camera's position in B [m])."""
    at = {int(t): i for i, t in enumerate(truth["t_ns"])}
    t_s, err, sig, nf = [], [], [], []
    for k, t in enumerate(msgs["t_ns"]):
        i, j = at.get(int(t)), at.get(int(msgs["t_prev_key_ns"][k]))
        if i is None or j is None or i == j or not bool(msgs["valid"][k]):
            continue
        q, r = msgs["q_bc"][k], r_cb_b
        r1, C_MC = _camera(truth, i, q, r)
        r0, _ = _camera(truth, j, q, r)
        err.append(float(_angle(np.asarray(msgs["u_motion_c"][k], float), (r1 - r0) @ C_MC)))
        sig.append(float(msgs["sigma_rad"][k]))
        nf.append(int(msgs["n_features"][k]))
        t_s.append(t * 1e-9)
    return {
        "t_s": np.asarray(t_s),
        "error_rad": np.asarray(err),
        "sigma_rad": np.asarray(sig),
        "n_features": np.asarray(nf),
        "results": len(msgs["t_ns"]),
    }


def _errors(bag: dict, kind: str, msgs: dict) -> dict:
    truth = bag["topics"][T_TRUTH]
    return crater_errors(truth, msgs) if kind == "craters" else vo_errors(truth, msgs, vo_lever_arm(bag))


def _stats(e: dict, kind: str) -> dict:
    err, sig = e["error_rad"], e["sigma_rad"]
    out = {"samples": int(err.size)}
    if kind == "craters":
        out["fixes"] = int(e["fixes"])
        out["valid_fixes"] = int(e["n_per_fix"].size)
        out["craters_per_fix_median"] = float(np.median(e["n_per_fix"])) if e["n_per_fix"].size else None
        out["false_match_frac"] = float(e["false_match"].mean()) if err.size else None
        good = ~e["false_match"]
        err, sig = err[good], sig[good]
    else:
        out["results"] = int(e["results"])
        out["features_median"] = float(np.median(e["n_features"])) if e["n_features"].size else None
    scale = 1e6 if kind == "craters" else 1e3
    unit = "urad" if kind == "craters" else "mrad"
    if err.size:
        out[f"error_median_{unit}"] = float(np.median(err) * scale)
        out[f"error_p95_{unit}"] = float(np.quantile(err, 0.95) * scale)
        # per-axis sigma against the angle: sqrt(2) sigma is the angle's RMS if the model holds
        denom = np.sqrt(2.0) * sig if kind == "craters" else sig
        out["error_over_sigma_rms"] = float(np.sqrt(np.mean((err / denom) ** 2)))
    return out


def camera_nav(bag: dict) -> dict | None:
    """{"craters" | "vo": {"image": stats, "model": stats}} for each image-based path that flew
    beside its performance model; None when none did."""
    topics, truth = bag["topics"], bag["topics"].get(T_TRUTH)
    if truth is None:
        return None
    out = {}
    for kind, (t_img, t_model) in PATHS.items():
        if t_model not in topics or t_img not in topics:
            continue
        out[kind] = {
            path: _stats(_errors(bag, kind, topics[t]), kind) for path, t in (("image", t_img), ("model", t_model))
        }
    return out or None


def camera_nav_lines(m: dict | None) -> list[str]:
    """The comparison as text lines (empty when no image-based path flew)."""
    if not m:
        return []
    lines = ["camera navigation, image path against the performance model (same run):"]
    for kind, by in m.items():
        keys = [k for k in by["image"] if k != "samples"]
        lines.append(f"  {kind:<8} {'':<26} {'image':>12} {'model':>12}")
        for k in ["samples"] + keys:
            a, b = by["image"].get(k), by["model"].get(k)
            lines.append(f"  {'':<8} {k:<26} {_fmt(a):>12} {_fmt(b):>12}")
    return lines


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.3g}"
    return str(x)


def plot(bag: dict, path: str | None, segments=(), fig=None) -> str | None:
    """Measurement errors of the image path and of the performance model against time:
    crater bearings [urad] and VO direction [mrad]."""
    from atlas_sim.analysis.plots import _figure, _legend, _save, _shade_phases

    truth = bag["topics"].get(T_TRUTH)
    kinds = [k for k, (ti, tm) in PATHS.items() if ti in bag["topics"] and tm in bag["topics"]]
    if truth is None or not kinds:
        return None
    fig, axs = _figure(len(kinds), 1, (8, 3.0 * len(kinds) + 1.0), fig, sharex=True, squeeze=False)
    axs = axs[:, 0]
    _shade_phases(fig, axs, segments)
    for ax, kind in zip(axs, kinds):
        scale, unit = (1e6, "urad") if kind == "craters" else (1e3, "mrad")
        for path, topic, color in (("image", PATHS[kind][0], "C0"), ("model", PATHS[kind][1], "C1")):
            e = _errors(bag, kind, bag["topics"][topic])
            ax.plot(e["t_s"], e["error_rad"] * scale, ".", ms=2, color=color, label=f"{path} path")
        ax.set_yscale("log")
        ax.set_ylabel(f"{'crater bearing' if kind == 'craters' else 'VO direction'} error [{unit}]")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axs[-1].set_xlabel("sim time [s]")
    axs[0].set_title("Camera navigation: image path and performance model against the truth")
    return _save(fig, path)
