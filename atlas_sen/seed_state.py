"""The PCG64 state of ``Generator(PCG64(SeedSequence(entropy, spawn_key)))``, without the objects.

Purpose
    The crater catalogue draws every tile from its own generator, seeded with the run seed
    and the tile's spawn key. Building ``SeedSequence`` and ``PCG64`` costs about 0.1 ms a
    tile, most of the catalogue's generation time. ``TileStreams`` computes the same 128-bit
    PCG64 state (the SeedSequence entropy hash, ``generate_state(4, uint64)`` and PCG64's
    seeding) with the kernel ``seed_words`` and a few Python integer operations, and sets
    it on one reused bit generator: the draws are those of a fresh generator, bit for bit.
Assumptions
    numpy's SeedSequence algorithm (pool size 4, the hash constants below; numpy >= 1.19,
    where the run entropy is padded with zeros to the pool size when a spawn key is given)
    and PCG64's ``pcg64_set_seed`` (the seed words as (high, low) 128-bit halves, the
    default 128-bit multiplier). ``tests/test_sen_seed_state.py`` checks the states
    against numpy's own objects over many seeds and keys.
Limitations
    Entropy and spawn-key entries are non-negative integers below 2^64 (the run seed) and
    2^32 (the key words: CRC-32 stream keys and tile indices).
References
    numpy/random/bit_generator.pyx (SeedSequence), numpy/random/src/pcg64 (pcg64_set_seed);
    O'Neill, PCG: A Family of Simple Fast Space-Efficient Statistically Good Algorithms (2014).
"""

from __future__ import annotations

import numpy as np

from atlas_core.jit import kernel

POOL_SIZE = 4
INIT_A, MULT_A = 0x43B0D7E5, 0x931E8875
INIT_B, MULT_B = 0x8B51F9DD, 0x58F38DED
MIX_MULT_L, MIX_MULT_R = 0xCA01F9DD, 0x4973F715
MASK32 = 0xFFFFFFFF
PCG_MULT_128 = 0x2360ED051FC65DA44385DF649FCCF645
MASK128 = (1 << 128) - 1


@kernel(inline="always")
def _mul32(a, b):
    """(a * b) mod 2^32 of 32-bit words, in 64-bit signed arithmetic without overflow."""
    return ((a & 0xFFFF) * b + ((((a >> 16) * b) & 0xFFFF) << 16)) & 0xFFFFFFFF


@kernel(inline="always")
def _hashmix(value, hc):
    """SeedSequence's hashmix of ``value``; the hash constant hc[0] advances."""
    value = value ^ hc[0]
    hc[0] = _mul32(hc[0], 0x931E8875)
    value = _mul32(value, hc[0])
    return value ^ (value >> 16)


@kernel(inline="always")
def _mix(x, y):
    r = (_mul32(0xCA01F9DD, x) - _mul32(0x4973F715, y)) & 0xFFFFFFFF
    return r ^ (r >> 16)


@kernel
def seed_words(entropy, out):
    """The 8 32-bit words of ``SeedSequence(...).generate_state(8, uint32)`` for the assembled
    entropy words (int64, each < 2^32: run entropy padded to 4 words, then the spawn key)
    into out (int64, 8)."""
    pool = np.zeros(4, dtype=np.int64)
    hc = np.empty(1, dtype=np.int64)
    hc[0] = 0x43B0D7E5
    n = entropy.shape[0]
    for i in range(4):
        pool[i] = _hashmix(entropy[i] if i < n else 0, hc)
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hc))
    for i_src in range(4, n):
        for i_dst in range(4):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(entropy[i_src], hc))
    h = 0x8B51F9DD
    for i in range(out.shape[0]):
        v = pool[i % 4] ^ h
        h = _mul32(h, 0x58F38DED)
        v = _mul32(v, h)
        out[i] = v ^ (v >> 16)


def _words(n: int) -> list[int]:
    """SeedSequence's little-endian 32-bit words of a non-negative integer (0: one word)."""
    if n == 0:
        return [0]
    w = []
    while n > 0:
        w.append(n & MASK32)
        n >>= 32
    return w


class TileStreams:
    """Generators of ``SeedSequence(entropy=seed, spawn_key=key + sub_key)``, one reused object.

    ``generator(sub_key)`` returns the shared Generator, reseeded; it is valid until the next
    call (draw from it before asking for another stream).
    """

    def __init__(self, seed: int, key: tuple[int, ...]):
        run = _words(int(seed))
        if len(run) < POOL_SIZE:
            run = run + [0] * (POOL_SIZE - len(run))
        self._head = run + [int(k) for k in key]
        n = len(self._head)
        self._entropy = np.zeros(n + 8, dtype=np.int64)  # room for a sub-key of up to 8 words
        self._entropy[:n] = self._head
        self._n_head = n
        self._w = np.zeros(8, dtype=np.int64)
        self.bits = np.random.PCG64(0)
        self.rng = np.random.Generator(self.bits)

    def state(self, sub_key) -> tuple[int, int]:
        """(state, inc) of PCG64 seeded from the stream of ``sub_key`` (each entry < 2^32)."""
        n0 = self._n_head
        m = len(sub_key)
        e = self._entropy
        e[n0 : n0 + m] = sub_key
        seed_words(e[: n0 + m], self._w)
        w = self._w.tolist()
        seed = (w[1] << 96) | (w[0] << 64) | (w[3] << 32) | w[2]
        seq = (w[5] << 96) | (w[4] << 64) | (w[7] << 32) | w[6]
        inc = ((seq << 1) | 1) & MASK128
        s = (inc + seed) & MASK128
        s = (s * PCG_MULT_128 + inc) & MASK128
        return s, inc

    def generator(self, sub_key) -> np.random.Generator:
        s, inc = self.state(sub_key)
        self.bits.state = {"bit_generator": "PCG64", "state": {"state": s, "inc": inc}, "has_uint32": 0, "uinteger": 0}
        return self.rng
