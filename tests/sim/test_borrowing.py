"""Borrowed views change no bit: the golden cases with ``SCANVIB_NO_BORROW=1`` in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from scanvib import kernel_cache
from scanvib.sim import borrowing

#: The golden runs (tests/test_golden.py), single and in a batch, and the identification's
#: segment simulator (the other user of borrowed views).
SCRIPT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from scanvib.config.params import PRESETS
    from scanvib.identify.segments import SegmentOutputs, pack_plant, shoot
    from scanvib.sim import borrowing
    from scanvib.sim.batch import simulate_many
    from scanvib.sim.simulate import simulate

    paper = PRESETS["paper"]
    runs = [paper, paper.with_values("controller", beta=5.0),
            paper.with_values("controller", kind="passive"),
            paper.with_values("controller", alpha=5000.0)]  # unstable: screened in the batch
    out = {"enabled": np.array([borrowing.ENABLED])}
    for i, config in enumerate(runs[:3]):
        out[f"single{i}"] = simulate(config).data
    batch = simulate_many(runs, keep_trajectories=True, parallel=False)
    out["metrics"], out["reason"] = batch.metrics, batch.reason
    for i, t in enumerate(batch.trajectories):
        out[f"traj{i}"] = t
    n = 3000
    u = 0.05 * np.sin(np.arange(n) * 2e-3)
    seg = SegmentOutputs(np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 2)), np.zeros((2, 2)))
    p = pack_plant({"bt_mt": 0.55, "ct_mt": 0.55, "ks_ms": 2518.0, "cs_ms": 1.88, "d": 0.9})
    y0 = np.array([[0.0, 1e-4, 0.0], [0.02, -2e-4, 0.01]])
    fail = shoot(p, u, np.array([0, 1500]), np.array([1500, n]), y0, 1e-3, 4, seg)
    out["shoot"] = np.concatenate([[fail], *(np.ravel(a) for a in seg)])
    np.savez(sys.argv[1], **out)
    """
)


def _run(tmp_path: Path, name: str, switch: str | None) -> dict[str, np.ndarray]:
    env = {k: v for k, v in os.environ.items() if k != borrowing.SWITCH}
    if switch is not None:
        env[borrowing.SWITCH] = switch
    script = tmp_path / "golden.py"
    script.write_text(SCRIPT)
    target = tmp_path / f"{name}.npz"
    subprocess.run([sys.executable, str(script), str(target)], env=env, check=True)
    with np.load(target) as data:
        return dict(data)


def test_golden_cases_are_the_same_bits_without_borrowed_views(tmp_path: Path) -> None:
    borrowed = _run(tmp_path, "borrowed", None)
    counted = _run(tmp_path, "counted", "1")
    assert bool(borrowed.pop("enabled")[0]) and not bool(counted.pop("enabled")[0])
    assert borrowed.keys() == counted.keys()
    for key, value in borrowed.items():
        assert value.shape == counted[key].shape and value.tobytes() == counted[key].tobytes(), key
    assert np.isnan(borrowed["metrics"][3]).all() and borrowed["traj3"].shape == (0, 12)


def test_the_switch_is_part_of_the_kernel_cache_key(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    assert borrowing.SWITCH in kernel_cache.BUILD_SWITCHES
    monkeypatch.delenv(borrowing.SWITCH, raising=False)
    plain = kernel_cache.source_digest()
    monkeypatch.setenv(borrowing.SWITCH, "1")
    assert kernel_cache.source_digest() != plain
