"""Loop margins against analytic loops and python-control's own result."""

import math

import control as ct
import numpy as np
import pytest

from atlas_sim.linear.margins import Margins, Requirements, margins


def test_third_order_loop_against_the_analytic_margins():
    # L = K / (s (s+1) (s+2)): phase -180 deg at w = sqrt(2), where |L| = K / 6
    K = 4.0
    L = ct.tf([K], [1, 3, 2, 0])
    m = margins(L)
    assert m.phase_crossover_radps == pytest.approx(math.sqrt(2.0), rel=1e-9)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(6.0 / K), rel=1e-9)
    gm, pm, _sm, wpc, wgc, _ = ct.stability_margins(L)
    assert m.phase_margin_deg == pytest.approx(pm, rel=1e-12)
    assert m.crossover_radps == pytest.approx(wgc, rel=1e-12)
    # at the gain crossover |L(j w)| = 1
    assert abs(
        K / (m.crossover_radps * abs(1j * m.crossover_radps + 1) * abs(1j * m.crossover_radps + 2))
    ) == pytest.approx(1.0, rel=1e-9)
    assert m.stable
    # K = 6 is the stability limit: K = 7 is unstable and fails every requirement
    bad = margins(ct.tf([7.0], [1, 3, 2, 0]))
    assert not bad.stable and not any(bad.passes(Requirements()).values())


def test_integrator_with_delay_delay_margin():
    # L = wc / s e^{-s tau}: PM = 90 deg - wc tau, delay margin = (pi/2) / wc - tau
    wc, tau = 2.0, 0.2
    num, den = ct.pade(tau, 8)
    L = ct.tf([wc], [1, 0]) * ct.tf(num, den)
    m = margins(L)
    assert m.crossover_radps == pytest.approx(wc, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(90.0 - math.degrees(wc * tau), abs=1e-3)
    assert m.delay_margin_s == pytest.approx(math.pi / 2 / wc - tau, abs=1e-4)


@pytest.mark.parametrize("KT", [0.2, 0.5, 0.9])
def test_discrete_integrator_with_one_step_delay(KT):
    # L(z) = K T / (z (z - 1)): angle L = -(3 theta / 2 + pi / 2), so the phase crosses -180 deg
    # at theta = w T = pi / 3, where |L| = K T / (2 sin(pi / 6)) = K T: GM = 1 / (K T);
    # closed loop z^2 - z + K T: stable for K T < 1
    T = 0.25
    L = ct.tf([KT], [1, -1, 0], T)
    m = margins(L)
    assert m.stable
    assert m.phase_crossover_radps == pytest.approx(math.pi / (3 * T), rel=1e-6)
    assert m.gain_margin_db == pytest.approx(20 * math.log10(1.0 / KT), rel=1e-6)
    assert not margins(ct.tf([1.1], [1, -1, 0], T)).stable


def test_requirements_and_json():
    m = Margins(7.0, 35.0, 0.3, 1.0, 3.0, True)
    assert all(m.passes(Requirements()).values())
    assert m.passes(Requirements(gain_margin_min_db=8.0))["gain_margin"] is False
    d = Margins(math.inf, 45.0, 0.5, 1.0, math.nan, True).as_dict()
    assert d["gain_margin_db"] is None and d["phase_crossover_radps"] is None and d["phase_margin_deg"] == 45.0
    # a conditionally stable loop: a downward margin of -4 dB fails a 6 dB requirement
    assert Margins(10.0, 40.0, 0.3, 1.0, 3.0, True, -4.0).passes(Requirements())["gain_margin"] is False
    assert Margins(10.0, 40.0, 0.3, 1.0, 3.0, True, -8.0).passes(Requirements())["gain_margin"] is True


def test_conditionally_stable_loop_has_both_gain_margins():
    # L = K (s + 1)^2 / s^3 (a type-3 loop): stable only for gains above a limit; the phase
    # crosses -180 deg at w = 1 where |L| = K (1 + 1)/1 = 2 K: stable for K > 1/2
    K = 2.0
    L = ct.tf([K, 2 * K, K], [1, 0, 0, 0])
    m = margins(L)
    assert m.stable
    assert m.gain_margin_db == math.inf
    assert m.gain_margin_down_db == pytest.approx(20 * math.log10(1.0 / (2 * K)), abs=1e-6)


def test_high_order_loops_agree_with_the_low_order_ones():
    # the third-order loop times 8 pole-zero pairs that cancel: 19 states
    K = 4.0
    L = ct.tf([K], [1, 3, 2, 0])
    pad = ct.tf([1.0], [1.0])
    for a in np.linspace(20.0, 90.0, 8):
        pad = pad * ct.tf([1.0, a], [1.0, a * (1 + 1e-12)])
    big = ct.ss(L * pad)
    assert big.nstates > 8
    m, exact = margins(big), margins(L)
    assert m.gain_margin_db == pytest.approx(exact.gain_margin_db, abs=1e-6)
    assert m.phase_margin_deg == pytest.approx(exact.phase_margin_deg, abs=1e-6)
    assert m.crossover_radps == pytest.approx(exact.crossover_radps, rel=1e-9)


def _resonant_loop():
    # a rigid-body attitude loop (PD on a double integrator, with a lag) times a lightly damped
    # slosh-like pole-zero pair (zero at 2.2 rad/s below the pole at 2.5 rad/s, as a slosh mode
    # gives): its peak lifts |L| above 1 at 2.36 rad/s with the phase at +30 deg (-330 deg)
    rigid = ct.tf([2.0, 1.0], [1.0, 0.0, 0.0]) * ct.tf([1.0], [0.25, 1.0])
    wz, wp, zeta = 2.2, 2.5, 0.01
    return rigid * ct.tf([1 / wz**2, 2 * zeta / wz, 1.0], [1 / wp**2, 2 * zeta / wp, 1.0])


def test_a_phase_stabilised_resonance_is_judged_by_its_distance_to_the_critical_point():
    L = _resonant_loop()
    m = margins(L)
    # independent truth: the closed loop's characteristic polynomial has no root in the right half-plane
    num, den = (np.atleast_1d(np.squeeze(x)) for x in ct.tfdata(L))
    assert np.all(np.roots(np.polyadd(den, num)).real < 0)
    assert m.stable
    # three gain crossovers; the resonance's reads +30 deg, 150 deg from the critical point
    w = np.logspace(-1, 1.5, 20000)
    H = np.asarray(ct.frequency_response(L, w).complex).ravel()
    phases = np.degrees(np.angle(H[np.flatnonzero(np.diff(np.sign(np.abs(H) - 1.0)) != 0)]))
    assert len(phases) == 3 and phases[1] > 0.0
    assert m.phase_margin_deg == pytest.approx(min(180.0 - abs(phases)), abs=0.2)
    # the delay margin means what it says: a delay a little shorter keeps the loop stable, a
    # little longer destabilises it (10th-order Pade, far more accurate than the margin here)
    for factor, stable in ((0.97, True), (1.03, False)):
        num_d, den_d = ct.pade(factor * m.delay_margin_s, 10)
        cl = ct.feedback(L * ct.tf(num_d, den_d), 1)
        assert bool(np.all(cl.poles().real < 0)) is stable, factor


def test_a_mode_the_loop_cannot_see_does_not_make_it_unstable():
    # a stable first-order loop with an extra diverging state: hidden (neither driven by the
    # break's input nor seen at its output) it does not count; driven and seen, it does
    A = np.array([[-1.0, 0.0], [0.0, 0.5]])
    hidden = ct.ss(A, [[1.0], [0.0]], [[2.0, 0.0]], [[0.0]])
    seen = ct.ss(A, [[1.0], [1.0]], [[2.0, 0.001]], [[0.0]])  # s^2 + 2.501 s - 1.499: a root at +0.5
    assert margins(hidden).stable
    assert not margins(seen).stable
