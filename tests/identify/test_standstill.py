"""The exact extent of the leading standstill in the drive identification (issue 23).

:func:`scanvib.identify.drive.standstill` masks the samples before the input
first leaves 0, less the last of them (its reading may already see the first
input). The head accelerometer's offset is the mean over that mask. A mask one
sample too long takes in a reading that sees the drive start; these logs make
that sample different, so its extent shows in the offset to the last digit.
"""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.identify.drive import fit_drive, standstill
from scanvib.identify.logs import Log

H = 1e-3  # s
BT_MT, CT_MT = 2.0, 5.0  # Eq. (1): dẋ_t/dt = -(c_t/m_t)·ẋ_t + (b_t/m_t)·u
HEAD_OFFSET = 0.25  # m/s², the head accelerometer's reading at rest
FIRST_SEEN = 7.0  # m/s², the reading of the last zero-input sample (sees the first input)


def drive_log(n: int, first: int) -> Log:
    """A log whose input is 0 for samples 0 ... first - 1 and steps to 0.1 at ``first``.

    The drive follows Eq. (1) (explicit Euler at H); the head accelerometer reads
    HEAD_OFFSET at rest, FIRST_SEEN at sample first - 1, and a moving value after.
    """
    t = np.arange(n) * H
    u = np.where(np.arange(n) >= first, 0.1, 0.0)
    u[first + n // 3 :] = -0.05  # a second level, so that b and c separate
    v = np.zeros(n)
    for k in range(n - 1):
        v[k + 1] = v[k] + H * (-CT_MT * v[k] + BT_MT * u[k])
    u_prev = np.concatenate([[0.0], u[:-1]])
    drive_acc = -CT_MT * v + BT_MT * u_prev
    head_acc = np.full(n, HEAD_OFFSET)
    if first > 0:
        head_acc[first - 1] = FIRST_SEEN
    head_acc[first:] = HEAD_OFFSET + 3.0 + np.sin(np.arange(n - first))
    return Log(t=t, u=u, drive_vel=v, drive_acc=drive_acc, head_acc=head_acc)


@pytest.mark.parametrize("first", [50, 51, 137, 400])
def test_the_mask_ends_one_sample_before_the_input_leaves_zero(first: int) -> None:
    log = drive_log(1000, first)
    assert log.u[first - 1] == 0.0 != log.u[first]
    mask = standstill(log)
    np.testing.assert_array_equal(np.flatnonzero(mask), np.arange(first - 1))


@pytest.mark.parametrize("first", [0, 1, 49])
def test_a_standstill_shorter_than_min_samples_is_none(first: int) -> None:
    assert not standstill(drive_log(1000, first)).any()
    assert not standstill(drive_log(1000, first), min_samples=first + 1).any()


def test_min_samples_counts_the_samples_before_the_input() -> None:
    log = drive_log(1000, 80)
    assert standstill(log, min_samples=80).sum() == 79  # 80 zero-input samples: enough
    assert not standstill(log, min_samples=81).any()


def test_a_log_that_never_moves_is_standstill_but_its_last_sample() -> None:
    n = 300
    log = Log(t=np.arange(n) * H, u=np.zeros(n), drive_vel=np.zeros(n),
              drive_acc=np.zeros(n), head_acc=np.zeros(n))  # fmt: skip
    np.testing.assert_array_equal(np.flatnonzero(standstill(log)), np.arange(n - 1))


@pytest.mark.parametrize("first", [120, 333])
def test_the_head_offset_is_the_mean_over_the_exact_standstill(first: int) -> None:
    fit = fit_drive([drive_log(2000, first)])
    (cal,) = fit.calibrations
    assert cal.standstill == first - 1
    # Every masked reading is HEAD_OFFSET: the mean is exact. One more sample would
    # add (FIRST_SEEN - HEAD_OFFSET) / first ≥ 0.02 m/s².
    assert cal.head_offset == HEAD_OFFSET
    assert fit.bt_mt.value == pytest.approx(BT_MT, rel=1e-2)
