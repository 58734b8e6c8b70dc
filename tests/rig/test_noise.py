"""Counter-based noise: bit-exact against a pure-Python SplitMix64, and its statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from scanvib.rig import noise

MASK = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15


def ref_mix64(z: int) -> int:
    """SplitMix64's finaliser on Python ints, wrapped to 64 bits."""
    z &= MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return z ^ (z >> 31)


def ref_stream_key(seed: int, stream: int) -> int:
    return ref_mix64((ref_mix64(seed) + (stream + 1) * GAMMA) & MASK)


def ref_draw(key: int, j: int) -> int:
    return ref_mix64((key + (j + 1) * GAMMA) & MASK)


def ref_standard_normal(key: int, j: int) -> float:
    a, b = ref_draw(key, 2 * j), ref_draw(key, 2 * j + 1)
    u1 = ((a >> 11) + 1) * 2.0**-53
    u2 = (b >> 11) * 2.0**-53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


def key_of(seed: int, stream: int) -> np.uint64:
    """The stream key as numpy.uint64 (numba hands a uint64 back to Python as an int)."""
    return np.uint64(noise.stream_key(seed, stream))


SEEDS = [0, 1, 2, 12345, 2**32 + 7, 2**62 + 3, 2**63 - 1]
INDICES = [0, 1, 2, 999, 2**20, 2**32 - 1, 2**40 - 1, 2**40, 2**40 + 12345]


def test_the_reference_is_splitmix64() -> None:
    """draw(key, j) is output j + 1 of SplitMix64 seeded with key (published first output)."""
    assert ref_draw(0, 0) == 0xE220A8397B1DCDAF
    state, outputs = 0, []
    for _ in range(3):
        state = (state + GAMMA) & MASK
        outputs.append(ref_mix64(state))
    assert outputs == [ref_draw(0, j) for j in range(3)]


@pytest.mark.parametrize("seed", SEEDS)
def test_numba_matches_the_python_reference_bit_for_bit(seed: int) -> None:
    for stream in (noise.SCAN_DRIVE, noise.SCAN_HEAD, noise.CAL_DRIVE, noise.CAL_HEAD):
        key = ref_stream_key(seed, stream)
        assert noise.stream_key(seed, stream) == key
        for j in INDICES:
            assert noise.mix64(np.uint64(key ^ j)) == ref_mix64(key ^ j)
            assert noise.draw(np.uint64(key), j) == ref_draw(key, j)
            # Bit for bit: the same float, not merely close.
            assert noise.standard_normal(np.uint64(key), j) == ref_standard_normal(key, j)
            # A kernel may count samples in uint64: same draw.
            assert noise.standard_normal(np.uint64(key), np.uint64(j)) == ref_standard_normal(
                key, j
            )
        block = noise.standard_normal_block(np.uint64(key), 2**40 - 50, 100)
        expected = [ref_standard_normal(key, 2**40 - 50 + k) for k in range(100)]
        assert block.tolist() == expected


def test_uniforms_reach_their_bounds() -> None:
    """u1 = 2⁻⁵³ (the smallest) gives the largest |x| = √(106 ln 2); no log(0)."""
    assert math.sqrt(-2.0 * math.log(2.0**-53)) == pytest.approx(8.5717, abs=1e-4)
    key = key_of(5, 0)
    draws = noise.standard_normal_block(key, 0, 10_000)
    assert np.all(np.isfinite(draws)) and np.max(np.abs(draws)) < 8.572


N = 200_000


@pytest.mark.parametrize(("seed", "start"), [(0, 0), (2**63 - 1, 2**40)])
def test_draws_are_standard_normal_and_white(seed: int, start: int) -> None:
    x = noise.standard_normal_block(key_of(seed, noise.SCAN_DRIVE), start, N)
    y = noise.standard_normal_block(key_of(seed, noise.SCAN_HEAD), start, N)
    # Bounds at 5 standard errors: a chance failure has probability < 1e-6 per check.
    assert abs(np.mean(x)) < 5 / math.sqrt(N)
    assert abs(np.std(x) - 1.0) < 5 / math.sqrt(2 * N)
    assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 5 / math.sqrt(N)
    assert abs(np.corrcoef(x, y)[0, 1]) < 5 / math.sqrt(N)
    assert stats.kstest(x, stats.norm.cdf).pvalue > 1e-3
    assert stats.kstest(y, stats.norm.cdf).pvalue > 1e-3


def test_consecutive_seeds_give_uncorrelated_streams() -> None:
    """Studies run seeds base + k: neighbouring seeds must not share noise."""
    x = noise.standard_normal_block(key_of(41, noise.SCAN_HEAD), 0, N)
    y = noise.standard_normal_block(key_of(42, noise.SCAN_HEAD), 0, N)
    z = noise.standard_normal_block(key_of(41, noise.CAL_HEAD), 0, N)
    assert abs(np.corrcoef(x, y)[0, 1]) < 5 / math.sqrt(N)
    assert abs(np.corrcoef(x, z)[0, 1]) < 5 / math.sqrt(N)


def test_a_draw_depends_only_on_seed_stream_and_index() -> None:
    key = key_of(2024, noise.SCAN_HEAD)
    whole = noise.standard_normal_block(key, 0, 2000)
    assert np.array_equal(noise.standard_normal_block(key, 1000, 1000), whole[1000:])
    assert np.array_equal(noise.standard_normal_block(key_of(2024, 1), 0, 2000), whole)
    other = noise.standard_normal_block(key_of(2025, noise.SCAN_HEAD), 0, 2000)
    assert not np.any(other == whole)
    assert noise.standard_normal_block(key, 0, 0).shape == (0,)
