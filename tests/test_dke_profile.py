"""DKE actuator-profile timeline and the held spherical-harmonic update."""

import numpy as np
import pytest

from atlas_core.config import build
from atlas_dke.model import DkeModel
from atlas_dke.params import Params
from atlas_dke.profile import ProfileTimeline

Z3 = [0.0, 0.0, 0.0]


def _add(tl, t0, t1, fx):
    tl.add([t0, t1], [fx, 0, 0], [fx, 0, 0], Z3, Z3, Z3, 5, [0.0] * 5, [0.0] * 5)


def test_newer_profile_supersedes_from_its_start_and_gaps_are_zero():
    tl = ProfileTimeline()
    _add(tl, 0, 250, 1.0)
    _add(tl, 125, 375, 2.0)  # overlaps: wins from 125 on
    _add(tl, 500, 600, 3.0)  # leaves a gap [375, 500)
    p = tl.pieces(0, 700)
    assert [(a, b, s.f0[0] if s else None) for a, b, s in p] == [
        (0, 125, 1.0),
        (125, 375, 2.0),
        (375, 500, None),
        (500, 600, 3.0),
        (600, 700, None),
    ]


def test_truncated_segment_keeps_its_ramp():
    tl = ProfileTimeline()
    tl.add([0, 100], [0, 0, 0], [100.0, 0, 0], Z3, Z3, Z3, 5, [0.0] * 5, [1.0] * 5)
    _add(tl, 40, 100, 7.0)
    s = tl.segments[0]
    assert s.t1_ns == 40 and s.f1[0] == pytest.approx(40.0) and s.md1[0] == pytest.approx(0.4)


def test_wrong_tank_count_is_refused():
    tl = ProfileTimeline(5)
    with pytest.raises(ValueError, match="n_tanks"):
        tl.add([0, 10], [0.0] * 3, [0.0] * 3, Z3, Z3, Z3, 4, [0.0] * 4, [0.0] * 4)


def test_held_harmonics_match_stage_evaluation():
    # GIVEN the descent orbit in the degree-8 field, coasting 600 s
    out = {}
    for upd in (0.0, 1.0):
        p = build(
            Params, {"gravity": {"model": "sh", "degree": 8, "sh_update_s": upd}, "slosh": {"enabled": False}}, "p"
        )
        m = DkeModel(p, site={"lat_deg": 0.0, "lon_deg": 0.0, "height_m": 0.0})
        t = 0
        while t < 600 * 10**9:
            t += 125_000_000
            m.propagate(t)
        out[upd] = np.array(m.x[0:6])
    # THEN interpolating the harmonics between 1 s updates changes the state by < 1 mm, 1e-5 m/s
    # (measured 1.0e-4 m, 2.5e-7 m/s; the degree 3..8 terms themselves move it by ~39 m)
    assert np.linalg.norm(out[1.0][0:3] - out[0.0][0:3]) < 1e-3
    assert np.linalg.norm(out[1.0][3:6] - out[0.0][3:6]) < 1e-5
