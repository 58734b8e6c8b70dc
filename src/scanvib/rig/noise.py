"""Counter-based normal noise: SplitMix64 hashing and the Box-Muller transform.

Sample ``j`` of a stream is a pure function of ``(seed, stream, j)``, so a
compiled kernel draws any sample at any time, a batch gives the same noise
however it is split, and nothing is stored in advance. All integer arithmetic
is unsigned 64-bit with wrap-around (a C benchmark re-implements it exactly)::

    mix64(z):  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9
               z = (z ^ (z >> 27)) * 0x94D049BB133111EB
               return z ^ (z >> 31)
    stream_key(seed, stream) = mix64(mix64(seed) + (stream + 1) * GAMMA)
    draw(key, j)             = mix64(key + (j + 1) * GAMMA)          # j >= 0
    standard_normal(key, j): a = draw(key, 2j); b = draw(key, 2j + 1)
                             u1 = ((a >> 11) + 1) * 2**-53      # in (0, 1]
                             u2 = (b >> 11) * 2**-53            # in [0, 1)
                             return sqrt(-2 ln u1) * cos(2π u2)

with ``GAMMA = 0x9E3779B97F4A7C15``. The streams of a run are numbered
:data:`SCAN_DRIVE`, :data:`SCAN_HEAD`, :data:`CAL_DRIVE` and :data:`CAL_HEAD`.

In numba, ``uint64`` mixed with ``int64`` promotes to ``float64``, so every
operand is cast with ``np.uint64`` and the constants are ``np.uint64`` globals.
From Python, pass keys as ``numpy.uint64`` (as :attr:`SensorModel.keys
<scanvib.rig.sensors.SensorModel>` holds them): numba returns a ``uint64`` to
Python as an ``int``, and once a function has been compiled for an ``int64``
key, an ``int`` key above 2⁶³ - 1 raises ``OverflowError`` (never a wrong draw).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "CAL_DRIVE",
    "CAL_HEAD",
    "GAMMA",
    "MAX_SEED",
    "SCAN_DRIVE",
    "SCAN_HEAD",
    "draw",
    "mix64",
    "standard_normal",
    "standard_normal_block",
    "stream_key",
]

#: Stream numbers: an accelerometer during the scan, and during the standstill calibration.
SCAN_DRIVE, SCAN_HEAD, CAL_DRIVE, CAL_HEAD = 0, 1, 2, 3
#: Largest accepted seed (the kernels take it as a signed 64-bit integer).
MAX_SEED = 2**63 - 1
#: The SplitMix64 increment (odd; 2⁶⁴ divided by the golden ratio).
GAMMA = np.uint64(0x9E3779B97F4A7C15)
MIX1 = np.uint64(0xBF58476D1CE4E5B9)
MIX2 = np.uint64(0x94D049BB133111EB)
ONE = np.uint64(1)
TWO = np.uint64(2)
S30, S27, S31, S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)
#: 2⁻⁵³: maps a 53-bit integer onto [0, 1).
INV_2_53 = 2.0**-53
TWO_PI = 2.0 * math.pi


@njit(cache=True)
def mix64(z: np.uint64) -> np.uint64:
    """The SplitMix64 finaliser: a bijection of the 64-bit integers.

    Parameters
    ----------
    z : numpy.uint64
        Input word.

    Returns
    -------
    numpy.uint64
        The mixed word.

    Examples
    --------
    >>> hex(int(mix64(np.uint64(0)))), hex(int(mix64(GAMMA)))
    ('0x0', '0xe220a8397b1dcdaf')
    """
    z = np.uint64(z)
    z = (z ^ (z >> S30)) * MIX1
    z = (z ^ (z >> S27)) * MIX2
    return z ^ (z >> S31)


@njit(cache=True)
def stream_key(seed: int, stream: int) -> np.uint64:
    """The key of one noise stream of a run: ``mix64(mix64(seed) + (stream + 1)·GAMMA)``.

    Parameters
    ----------
    seed : int
        The run's seed, 0 ≤ seed ≤ :data:`MAX_SEED`.
    stream : int
        Stream number ≥ 0 (:data:`SCAN_DRIVE` ... :data:`CAL_HEAD`).

    Returns
    -------
    numpy.uint64
        The key :func:`draw` and :func:`standard_normal` take.

    Examples
    --------
    >>> stream_key(0, SCAN_DRIVE) == stream_key(0, SCAN_DRIVE) != stream_key(0, SCAN_HEAD)
    True
    """
    return mix64(mix64(np.uint64(seed)) + (np.uint64(stream) + ONE) * GAMMA)


@njit(cache=True)
def draw(key: np.uint64, j: int) -> np.uint64:
    """Uniform 64-bit word ``j`` ≥ 0 of the stream ``key``: ``mix64(key + (j + 1)·GAMMA)``.

    Examples
    --------
    >>> key = np.uint64(stream_key(1, SCAN_DRIVE))
    >>> draw(key, 5) == draw(key, 5) != draw(key, 6)
    True
    """
    return mix64(np.uint64(key) + (np.uint64(j) + ONE) * GAMMA)


@njit(cache=True)
def standard_normal(key: np.uint64, j: int) -> float:
    """Standard normal sample ``j`` ≥ 0 of the stream ``key`` (Box-Muller from words 2j, 2j+1).

    Parameters
    ----------
    key : numpy.uint64
        The stream's key (:func:`stream_key`).
    j : int
        Sample index, 0 ≤ j < 2⁶².

    Returns
    -------
    float
        A draw of N(0, 1); always finite (|x| ≤ √(2·53·ln 2) ≈ 8.57).

    Examples
    --------
    >>> key = np.uint64(stream_key(7, SCAN_HEAD))
    >>> x = standard_normal(key, 123)
    >>> x == standard_normal(key, 123) and abs(x) < 8.6
    True
    """
    jj = TWO * np.uint64(j)
    a = draw(key, jj)
    b = draw(key, jj + ONE)
    u1 = float((a >> S11) + ONE) * INV_2_53
    u2 = float(b >> S11) * INV_2_53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(TWO_PI * u2)


@njit(cache=True)
def standard_normal_block(key: np.uint64, start: int, count: int) -> np.ndarray:
    """Samples ``start`` ... ``start + count - 1`` of the stream ``key``.

    Parameters
    ----------
    key : numpy.uint64
        The stream's key (:func:`stream_key`).
    start : int
        First sample index, ≥ 0.
    count : int
        Number of samples, ≥ 0.

    Returns
    -------
    numpy.ndarray
        Shape (count,), float64: ``standard_normal(key, start + k)``.

    Examples
    --------
    >>> key = np.uint64(stream_key(3, CAL_DRIVE))
    >>> block = standard_normal_block(key, 10, 3)
    >>> bool(block[2] == standard_normal(key, 12)), block.shape
    (True, (3,))
    """
    out = np.empty(count)
    for k in range(count):
        out[k] = standard_normal(key, start + k)
    return out
