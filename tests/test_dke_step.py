"""DKE step kernel: the adapter's one call per step gives what the model's Python entries give."""

import numpy as np
import pytest

from atlas_core.module import RunContext
from atlas_dke.bench import profile_message, representative_profile
from atlas_dke.model import DkeModel
from atlas_dke.module import DkeModule
from atlas_dke.propagation import S_N_SEG

P = 125_000_000
TRUTH, IMU, PROF = "/atlas/dke/truth", "/atlas/dke/imu_ideal", "/atlas/act/profile"
SITE = {"lat_deg": 8.5, "lon_deg": -15.0, "height_m": -1200.0}
FIELDS = (
    "r_bi_i_m",
    "v_bi_i_mps",
    "q_ib",
    "omega_bi_b_radps",
    "r_bl_l_m",
    "v_bl_l_mps",
    "q_lb",
    "altitude_m",
    "mass_kg",
    "r_cb_b_m",
    "inertia_c_b_kgm2",
    "slosh_x_b_m",
    "specific_force_b_mps2",
    "propellant_kg",
)  # in the order of the truth record (atlas_dke.propagation T_*)


def _ctx():
    return RunContext(name="dke", seed=3, period_ns=P, offset_ns=0, output_period_ns={TRUTH: P, IMU: 2 * P}, site=SITE)


def _long_profile(t0_ns, n_seg, thrust_n=18000.0, mdot_kgps=5.7):
    """n_seg segments of 10 ms from t0_ns (more than the staging buffers and the timeline hold at first)."""
    t = [t0_ns + 10_000_000 * i for i in range(n_seg + 1)]
    f = [thrust_n, 10.0, -5.0] * n_seg
    md = [mdot_kgps / 4] * 4 + [0.01]
    return (t, f, f, [0.0, 1.0, 0.0] * n_seg, [0.0, 1.0, 0.0] * n_seg, [0.0, 0.0, 0.0], 5, md * n_seg, md * n_seg)


def _reference_step(m: DkeModel, t_ns, profiles, due):
    """The same step through the model's Python entries (add_profile, propagate, truth_array, take_imu)."""
    for a in profiles:
        m.add_profile(*a)
    if t_ns > m.t_ns:
        m.propagate(t_ns)
    out = {}
    if TRUTH in due:
        out[TRUTH] = m.truth_array().copy()
    if IMU in due:
        out[IMU] = m.take_imu()
    return out


def _flat(msg):
    return np.concatenate([np.atleast_1d(np.asarray(getattr(msg, f), float)) for f in FIELDS])


def test_step_kernel_matches_the_python_entries_bit_for_bit():
    # GIVEN the adapter and a model of the same configuration
    mod = DkeModule({}, _ctx())
    ref = DkeModel(mod.cfg, mod.ctx.vehicle, SITE, mod.ctx.mission)
    rng = np.random.default_rng(4)
    for i in range(0, 41):
        t = i * P
        profiles = []
        if i > 0 and i % 2 == 1:
            k = (t - P) // 250_000_000
            profiles = [representative_profile(k, rng)]
            if i == 9:  # two profiles due at once: the later one supersedes from its first boundary
                profiles.append(representative_profile(k, rng))
            if i == 21:  # longer than the staging buffers and the timeline's first capacity
                profiles = [_long_profile(t - P, 300)]
        due = frozenset({TRUTH} | ({IMU} if i % 2 == 0 else set()))
        res = mod.step(t, {PROF: [profile_message(a) for a in profiles]} if profiles else {}, due)
        want = _reference_step(ref, t, profiles, due)
        # THEN the truth and the ideal increments are the same numbers
        tr = res.messages[TRUTH]
        got = _flat(tr)
        assert got.tobytes() == np.asarray(want[TRUTH], float).tobytes()
        if IMU in due:
            imu = res.messages[IMU]
            dt, dth, dv = want[IMU]
            assert imu.dt_s == dt and imu.dtheta_b_rad.tolist() == dth and imu.dv_b_mps.tolist() == dv
        assert mod.model.timeline.n == ref.timeline.n == int(mod.model.S[S_N_SEG])
    assert mod.model.timeline.capacity >= 300 and mod.model.pin_t.shape[0] >= 301


def test_truth_fields_are_fresh_arrays_of_the_message_dtypes():
    mod = DkeModule({}, _ctx())
    r0 = mod.step(0, {}, frozenset({TRUTH, IMU}))
    r1 = mod.step(P, {}, frozenset({TRUTH, IMU}))
    a, b = r0.messages[TRUTH], r1.messages[TRUTH]
    # a message is a value: the next step does not change the previous one's arrays
    assert not np.shares_memory(a.r_bi_i_m, b.r_bi_i_m) and not np.array_equal(a.r_bi_i_m, b.r_bi_i_m)
    assert not np.shares_memory(r0.messages[IMU].dv_b_mps, r1.messages[IMU].dv_b_mps)
    for f in FIELDS:
        v = getattr(b, f)
        assert isinstance(v, float) or (isinstance(v, np.ndarray) and v.dtype == np.float64)


def test_a_malformed_profile_is_refused():
    mod = DkeModule({}, _ctx())
    mod.step(0, {}, frozenset({TRUTH}))
    a = list(_long_profile(0, 2))
    a[7] = a[7][:-1]  # one mass flow missing
    with pytest.raises(ValueError, match="field lengths"):
        mod.step(P, {PROF: [profile_message(a)]}, frozenset({TRUTH}))
    a = list(_long_profile(0, 2))
    a[6] = 4
    with pytest.raises(ValueError, match="n_tanks"):
        mod.step(P, {PROF: [profile_message(a)]}, frozenset({TRUTH}))
