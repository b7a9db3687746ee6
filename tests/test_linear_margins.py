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
    assert abs(K / (m.crossover_radps * abs(1j * m.crossover_radps + 1) * abs(1j * m.crossover_radps + 2))) \
        == pytest.approx(1.0, rel=1e-9)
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
