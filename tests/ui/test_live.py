"""The page's curves: thinning and the spectrum of x̃̈_s, against analytic signals."""

from __future__ import annotations

import numpy as np
import pytest

from scanvib.ui.live import PLOT_POINTS, SPECTRUM_MAX_HZ, spectrum, thin


@pytest.mark.parametrize("n", [1, 3999, 4000, 4001, 300_001])
def test_thin_keeps_at_most_the_plot_points_and_the_first(n: int) -> None:
    kept = np.arange(n)[thin(n)]
    assert 1 <= kept.size <= PLOT_POINTS and kept[0] == 0
    assert kept.size >= min(n, PLOT_POINTS // 2)  # never thinner than needed (factor < 2)


def test_spectrum_reads_the_amplitudes_of_two_sines() -> None:
    # 0.3 m/s² at 8 Hz and 0.05 m/s² at 21 Hz (both on bins of a 20 s window), plus an offset
    t = np.arange(0.0, 21.0, 1e-4)
    x = 0.3 * np.sin(2 * np.pi * 8.0 * t) + 0.05 * np.cos(2 * np.pi * 21.0 * t) + 1.5
    f, a = spectrum(t, x, start=1.0)
    assert f[-1] <= SPECTRUM_MAX_HZ and f[1] - f[0] == pytest.approx(1 / 20.0, rel=1e-3)
    for freq, amp in ((8.0, 0.3), (21.0, 0.05)):
        k = int(np.argmin(np.abs(f - freq)))
        assert a[k] == pytest.approx(amp, rel=1e-3)
    assert a[0] < 1e-3  # the mean is removed
    assert spectrum(t[:3], x[:3], 0.0)[0].size == 0
