"""The C export's self-check: its own test vectors, compiled or emulated, before success.

:func:`self_check` replays the export's ``vectors.csv`` through the exported step
exactly as its README tells a user to: compiled with the C compiler found
(:func:`find_compiler`: ``$CC``, gcc, cc, clang) in a temporary folder, never in the
output folder. Without a compiler (or if it cannot build the code) the step is emulated
by :func:`emulate`: NumPy scalars of the export's type (``np.float32``/``np.float64``),
every operation of ``scanvib_ctrl.c`` in its order, each rounded as in C (IEEE, no
FMA contraction), so it gives the compiled program's numbers. The error is the one
``test_vectors.c`` bounds (:data:`scanvib.export.templates.ERROR_DEFINITION`);
:func:`refuse` turns a miss into the export's one-line ParameterError.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from scanvib.discrete.sampled import CATD, CU, CVTD, M_CMD, N_CTRL, N_MEAS, DiscreteDesign
from scanvib.errors import ParameterError
from scanvib.export.templates import ERROR_DEFINITION, SOURCE, TEST_PROGRAM, Precision, state_table

__all__ = [
    "CheckResult",
    "Replay",
    "emulate",
    "emulated_check",
    "find_compiler",
    "refuse",
    "self_check",
]

#: The reference states v_td, v̇_td: they keep running during a fault.
REFERENCE = (CVTD, CATD)


class Replay(NamedTuple):
    """Outputs of a replay: ``u`` (n,) in input units and ``fault`` (n,) after each step."""

    u: np.ndarray
    fault: np.ndarray


@dataclass(frozen=True)
class CheckResult:
    """A self-check: ``method`` (compiler or emulation), the ``max_error`` of u
    (:data:`~scanvib.export.templates.ERROR_DEFINITION`), fault-flag ``mismatches`` and
    ``passed`` (error ≤ tolerance and no mismatch)."""

    method: str
    max_error: float
    mismatches: int
    passed: bool

    def to_dict(self) -> dict[str, Any]:
        """The fields, for ``manifest.json``."""
        return asdict(self)


def find_compiler() -> str | None:
    """The C compiler of the self-check: ``$CC`` if it is on PATH, else gcc, cc, clang.

    Examples
    --------
    >>> cc = find_compiler()
    >>> cc is None or Path(cc).is_file()
    True
    """
    names = [os.environ.get("CC", ""), "gcc", "cc", "clang"]
    return next((path for name in names if name and (path := shutil.which(name))), None)


def emulate(design: DiscreteDesign, prec: Precision, data: np.ndarray, offsets: Any) -> Replay:
    """Replay ``data`` (:data:`scanvib.export.c.VECTOR_COLUMNS`) as ``scanvib_ctrl.c`` does.

    ``scanvib_ctrl_init``, ``scanvib_ctrl_set_offsets(offsets)``, then one
    ``scanvib_ctrl_step`` per row, all in the C type of ``prec``: the constants as their
    C literals (rounded to the type), the readings cast to it, every operation rounded.

    Examples
    --------
    In double precision the step is Python's, bit for bit:

    >>> from scanvib.config.params import PRESETS
    >>> from scanvib.discrete.controller import Controller
    >>> from scanvib.discrete.sampled import design_discrete
    >>> d = design_discrete(PRESETS["mems"])
    >>> m = np.column_stack([np.arange(50) * 1e-3, np.full((50, 3), 0.01), np.full(50, 0.05)])
    >>> replay = emulate(d, Precision("float64", "double", 1e-9, 1e-3), m, [0.0, 0.0])
    >>> bool(np.array_equal(replay.u, Controller(d).run(m[:, 1:5])))
    True
    """
    real = np.dtype(np.float32 if prec.ctype == "float" else np.float64).type
    zero, one, fin = real(0.0), real(1.0), math.isfinite
    table = [[real(x) for x in row] for row in state_table(design, prec)]
    bd = [[real(x) for x in row] for row in design.Bd]
    cu, du, fu = ([real(x) for x in row] for row in (design.Cu, design.Du, design.Fu))
    u_max, rate_step = real(design.u_max), real(design.rate_max * design.period)
    spike, spike_step = real(design.spike), real(design.spike * design.period)
    clip = [real(x) for x in design.clip]
    stuck, recover, monitor = int(design.stuck), int(design.recover), bool(design.monitor)
    c, low = [zero] * N_CTRL, [zero] * N_CTRL
    good, raw, cmd = [zero] * 3, [zero] * 2, zero
    c[CU] = u_prev = real(design.initial_u)
    same, ok, bad, fault, seen = [0, 0], 0, 0, False, False
    off = [real(offsets[0]), real(offsets[1])]
    out = Replay(np.empty(len(data)), np.empty(len(data), dtype=bool))
    for k, row in enumerate(data):
        m = [real(x) for x in row[1:5]]
        is_bad = False
        if monitor:  # is_fault
            is_bad = not fin(m[M_CMD])
            if not seen:
                good = [m[i] if fin(m[i]) else good[i] for i in range(3)]
                seen = True
            is_bad = is_bad or not all(fin(x) for x in m[:3])
            reach = spike_step * (real(bad) + one)
            is_bad = is_bad or (fin(m[0]) and abs(m[0] - good[0]) > reach)
            for i in (1, 2):
                x = m[i]
                is_bad = is_bad or (fin(x) and abs(x - good[i]) > spike)
                same[i - 1] = same[i - 1] + 1 if x == raw[i - 1] and abs(x) < clip[i - 1] else 0
                raw[i - 1] = x
                is_bad = is_bad or (stuck > 0 and same[i - 1] >= stuck)
        if is_bad:
            ok, bad, fault = 0, bad + 1, True
        else:
            ok, bad, good = ok + 1, 0, m[:3]
            fault = fault and ok < recover
        faulted = fault
        mc = [good[j] if faulted else m[j] for j in range(3)]
        mc = [x if monitor or fin(x) else zero for x in mc]
        cmd = m[M_CMD] if fin(m[M_CMD]) else cmd
        mc = [mc[0], mc[1] - off[0], mc[2] - off[1], cmd]
        u_law = zero
        for i in range(N_CTRL):
            u_law = u_law + cu[i] * c[i]
        for j in range(N_MEAS):
            u_law = u_law + du[j] * mc[j]
        u_free = u_law
        if faulted:
            u_free = zero
            for i in range(N_CTRL):
                u_free = u_free + fu[i] * c[i]
        u = u_free
        u = -u_max if -u_max > u else u
        u = u_max if u_max < u else u
        u = u_prev - rate_step if u_prev - rate_step > u else u
        u = u_prev + rate_step if u_prev + rate_step < u else u
        if faulted or (design.anti_windup and u != u_free):
            c[CU] = c[CU] + (u - u_law)
        live = [i for i in range(N_CTRL) if not faulted or i in REFERENCE]
        step = list(c)  # the new state, or (delta form) the increment
        for i in live:
            acc = zero
            for j in range(N_CTRL):
                acc = acc + table[i][j] * c[j]
            for j in range(N_MEAS):
                if not faulted or j == M_CMD:
                    acc = acc + bd[i][j] * mc[j]
            step[i] = acc
        for i in live:
            if prec.delta:  # compensated (Kahan) c += step
                y = step[i] - low[i]
                t = c[i] + y
                low[i] = (t - c[i]) - y
                c[i] = t
            else:
                c[i] = step[i]
        u_prev = u
        out.u[k], out.fault[k] = u, faulted
    return out


def emulated_check(
    design: DiscreteDesign, prec: Precision, data: np.ndarray, offsets: Any
) -> CheckResult:
    """:func:`emulate`, then ``test_vectors.c``'s verdict on it (u in column 5, flags in 6)."""
    replay = emulate(design, prec, data, offsets)
    ref = data[:, 5]
    rel = np.abs(replay.u - ref) / np.maximum(np.abs(ref), prec.floor * design.u_max)
    worst = float(np.max(np.where(np.isnan(rel), np.inf, rel)))
    mismatches = int(np.count_nonzero(replay.fault != (data[:, 6] != 0.0)))
    return CheckResult(f"numpy {prec.name} emulation", worst, mismatches,
                       worst <= prec.tolerance and mismatches == 0)  # fmt: skip


def _compiled_check(texts: dict[str, str], vectors: str, cc: str) -> CheckResult | str:
    """Build and run ``test_vectors`` in a temporary folder; the reason if it cannot build."""
    with tempfile.TemporaryDirectory(prefix="scanvib-export-check-") as tmp:
        folder = Path(tmp)
        for name, text in texts.items():
            (folder / name).write_text(text, encoding="utf-8")
        cmd = [cc, "-std=c99", "-O2", "-o", "test_vectors", TEST_PROGRAM, SOURCE, "-lm"]
        built = subprocess.run(cmd, cwd=folder, capture_output=True, text=True, timeout=120)
        if built.returncode != 0:
            return f"{Path(cc).name} failed: {(built.stderr.strip().splitlines() or ['?'])[0]}"
        ran = subprocess.run([str(folder / "test_vectors"), vectors], cwd=folder,
                             capture_output=True, text=True, timeout=600)  # fmt: skip
    found = re.search(r"^(PASS|FAIL): .*max error (\S+) .*mismatches (\d+)", ran.stdout, re.M)
    if found is None:
        return f"test_vectors exited {ran.returncode}: {ran.stdout.strip()[:80]}"
    passed = ran.returncode == 0 and found.group(1) == "PASS"
    return CheckResult(Path(cc).name, float(found.group(2)), int(found.group(3)), passed)


def self_check(
    texts: dict[str, str],
    design: DiscreteDesign,
    prec: Precision,
    vectors: tuple[str, np.ndarray, Any],
    compiler: str | None = "auto",
) -> tuple[CheckResult, str]:
    """Replay the export's vectors through its C: compiled, else emulated.

    Parameters
    ----------
    texts : dict
        The export's files by name (the C sources and the vectors file among them).
    design : DiscreteDesign
        The exported design.
    prec : Precision
        The exported precision (its tolerance is the verdict's).
    vectors : (str, numpy.ndarray, array_like)
        The vectors file's name in ``texts``, its rows (:data:`scanvib.export.c.VECTOR_COLUMNS`)
        and the offsets [drive, head] in m/s².
    compiler : str or None
        ``"auto"`` (:func:`find_compiler`), a compiler's name or path, or None (emulate).

    Returns
    -------
    result, note : CheckResult, str
        ``note`` says why the step was emulated ("" if it was compiled).

    Examples
    --------
    See :func:`scanvib.export.c.export_c`, which runs it before it reports success.
    """
    name, data, offsets = vectors
    cc = find_compiler() if compiler == "auto" else compiler
    note = "no C compiler found" if compiler == "auto" else "no compiler asked for"
    if cc is not None:
        compiled = _compiled_check(texts, name, cc)
        if isinstance(compiled, CheckResult):
            return compiled, ""
        note = compiled
    return emulated_check(design, prec, data, offsets), note


def refuse(check: CheckResult, prec: Precision, rate: float) -> None:
    """ParameterError (one line, naming the rate and precision) unless the C met its vectors.

    Examples
    --------
    >>> single = Precision("float32", "float", 1e-3, 1.0, True)
    >>> refuse(CheckResult("gcc", 2e-3, 0, False), single, 4000.0)
    Traceback (most recent call last):
    ...
    scanvib.errors.ParameterError: controller.sample_rate = 4000 Hz with precision = float32: ...
    """
    if check.passed:
        return
    raise ParameterError(
        f"controller.sample_rate = {rate:g} Hz with precision = {prec.name}: its C misses its "
        f"own test vectors (max error {check.max_error:.3g}, {check.mismatches} fault flags "
        f"differ; {check.method}); allowed: an error <= {prec.tolerance:g} (of "
        f"{ERROR_DEFINITION}); try the other precision or another rate"
    )
