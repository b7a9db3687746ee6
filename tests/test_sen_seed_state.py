"""TileStreams against numpy's own SeedSequence and PCG64: the same states and the same draws."""

import numpy as np
import pytest

from atlas_core.seeding import stream_key
from atlas_sen.seed_state import TileStreams, _words

SEEDS = [0, 1, 5, 2**32 - 1, 2**32, 2**63 + 12345, 2**64 - 1]


def numpy_generator(seed, key):
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(entropy=seed, spawn_key=key)))


@pytest.mark.parametrize("seed", SEEDS)
def test_states_equal_numpy(seed):
    # GIVEN the catalogue's stream key and sub-keys of 0 to 3 words, small and large
    key = tuple(stream_key("sen", "crater_catalogue"))
    ts = TileStreams(seed, key)
    rs = np.random.default_rng(seed % 1000)
    subs = [(), (0,), (2**32 - 1,), (3, 10, 20)]
    subs += [tuple(int(x) for x in rs.integers(0, 2**32, rs.integers(0, 4))) for _ in range(40)]
    for sub in subs:
        # THEN the PCG64 state is numpy's, bit for bit
        ref = np.random.PCG64(np.random.SeedSequence(entropy=seed, spawn_key=key + sub)).state["state"]
        assert ts.state(sub) == (ref["state"], ref["inc"]), sub


def test_draws_equal_numpy_in_any_order():
    # GIVEN the draws a tile takes (Poisson count, uniforms, normals), streams asked in any order
    key = (11, 22)
    ts = TileStreams(7, key)
    for sub in [(3, 10, 20), (0, 0, 0), (3, 10, 20), (5, 123456, 7)]:
        g, ref = ts.generator(sub), numpy_generator(7, key + sub)
        a = (g.poisson(30.5), g.random((4, 3)), g.standard_normal((4, 2)))
        b = (ref.poisson(30.5), ref.random((4, 3)), ref.standard_normal((4, 2)))
        assert a[0] == b[0]
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])


def test_words():
    assert _words(0) == [0]
    assert _words(2**32 + 3) == [3, 1]
