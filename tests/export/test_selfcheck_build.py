"""The compiled self-check of the C export (issue 23: survivors of the mutation run of
room ``export``): it builds with the README's command in a temporary folder, bounds
the build in time, names a compiler that fails and reads the test program's verdict.

Fake compilers (shell scripts) stand in for the outcomes a real one cannot be made
to give on demand; the one real build needs gcc.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from scanvib.config.params import PRESETS
from scanvib.discrete.sampled import design_discrete
from scanvib.export import selfcheck
from scanvib.export.c import MANIFEST, PRECISIONS, README, VECTORS, export_c
from scanvib.export.selfcheck import CheckResult, self_check

DOUBLE = PRECISIONS["float64"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, str], Any, Any]:
    """The texts an export checks (its files but README and manifest), design and vectors."""
    out = tmp_path_factory.mktemp("export") / "ctrl"
    config = PRESETS["mems"].with_values("simulation", duration=0.4, window_start=0.1)
    _, v = export_c(config, out, sample_rate=1000.0, compiler=None)
    texts = {p.name: p.read_text() for p in out.iterdir() if p.name not in (README, MANIFEST)}
    readme = (out / README).read_text()
    return texts, (design_discrete(v.config), v.data, v.offsets), readme


def fake_compiler(folder: Path, body: str, name: str = "fakecc") -> str:
    """A 'compiler' that runs ``body`` (sh) with the build's arguments."""
    path = folder / name
    path.write_text("#!/bin/sh\n" + body)
    path.chmod(0o755)
    return str(path)


def builds_program(folder: Path, program: str) -> str:
    """A compiler that writes ``program`` (sh) to the -o file: a test program of our own."""
    return fake_compiler(
        folder,
        'while [ $# -gt 0 ]; do if [ "$1" = -o ]; then out=$2; fi; shift; done\n'
        f'cat > "$out" <<\'EOF\'\n#!/bin/sh\n{program}\nEOF\nchmod +x "$out"\n',
    )


def check(exported, compiler: str) -> tuple[CheckResult, str]:
    texts, (design, data, offsets), _ = exported
    return self_check(texts, design, DOUBLE, (VECTORS, data, offsets), compiler)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_the_build_is_the_readmes_command_in_a_folder_removed_after(
    exported, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[tuple[list[str], dict[str, Any]]] = []
    run = subprocess.run

    def recording(cmd: list[str], **kwargs: Any) -> subprocess.CompletedProcess:
        calls.append((list(cmd), kwargs))
        return run(cmd, **kwargs)

    monkeypatch.setattr(selfcheck.subprocess, "run", recording)
    result, note = check(exported, "gcc")
    assert (result.method, result.passed, result.max_error, result.mismatches) == (
        "gcc", True, 0.0, 0)  # fmt: skip
    assert note == ""
    readme = exported[2]
    line = next(x for x in readme.splitlines() if x.strip().startswith("cc -std=c99"))
    (build, build_kw), (test, test_kw) = calls
    assert build == ["gcc", *line.split()[1:]]
    folder = Path(build_kw["cwd"])
    assert test == [str(folder / "test_vectors"), VECTORS]
    for kw in (build_kw, test_kw):  # output captured as text, every step bounded in time
        assert kw["capture_output"] is True and kw["text"] is True
        assert math.isfinite(kw["timeout"]) and kw["timeout"] > 0
    assert not folder.exists()


def test_a_compiler_that_fails_is_named_with_its_first_message(exported, tmp_path: Path) -> None:
    cc = fake_compiler(tmp_path, "echo 'fatal: cannot build' >&2\necho 'second line' >&2\nexit 1\n")
    result, note = check(exported, cc)
    assert note == "fakecc failed: fatal: cannot build"
    assert result.method == "numpy float64 emulation" and result.passed


def test_a_compiler_that_fails_silently_is_named(exported, tmp_path: Path) -> None:
    result, note = check(exported, fake_compiler(tmp_path, "exit 3\n", name="quiet"))
    assert note == "quiet failed: ?"
    assert result.method == "numpy float64 emulation"


def test_a_test_program_without_a_verdict_is_reported_and_emulated(
    exported, tmp_path: Path
) -> None:
    text = "x" * 100
    cc = builds_program(tmp_path, f"echo {text}\nexit 5")
    result, note = check(exported, cc)
    assert note == f"test_vectors exited 5: {text[:80]}"
    assert result.method == "numpy float64 emulation"


@pytest.mark.parametrize(
    ("output", "code", "passed"),
    [("PASS: 9 vectors, max error 1.5e-10 (bound 1e-09), fault-flag mismatches 0", 0, True),
     ("FAIL: 9 vectors, max error 0.25 (bound 1e-09), fault-flag mismatches 3", 1, False),
     ("PASS: 9 vectors, max error 0 (bound 1e-09), fault-flag mismatches 0", 1, False),
     ("FAIL: 9 vectors, max error 0 (bound 1e-09), fault-flag mismatches 0", 0, False)],
)  # fmt: skip
def test_the_verdict_is_read_from_the_test_programs_output(
    exported, tmp_path: Path, output: str, code: int, passed: bool
) -> None:
    cc = builds_program(tmp_path, f"echo 'time per step: 1 ns'\necho '{output}'\nexit {code}")
    result, note = check(exported, cc)
    words = output.split()
    error, mismatches = float(words[words.index("error") + 1]), int(words[-1])
    assert result == CheckResult("fakecc", error, mismatches, passed)
    assert note == ""


def test_no_compiler_asked_for_emulates(exported) -> None:
    texts, (design, data, offsets), _ = exported
    result, note = self_check(texts, design, DOUBLE, (VECTORS, data, offsets), None)
    assert note == "no compiler asked for"
    assert result.method == "numpy float64 emulation" and result.max_error == 0.0


def test_auto_without_a_compiler_on_path_emulates(exported, monkeypatch) -> None:
    monkeypatch.setenv("PATH", "")
    monkeypatch.delenv("CC", raising=False)
    texts, (design, data, offsets), _ = exported
    result, note = self_check(texts, design, DOUBLE, (VECTORS, data, offsets))
    assert note == "no C compiler found"
    assert result.mismatches == 0 and np.isfinite(result.max_error)


@pytest.mark.parametrize(
    ("present", "cc_env", "want"),
    [(["gcc", "cc", "clang", "mycc"], "mycc", "mycc"), (["gcc", "cc", "clang"], "nocc", "gcc"),
     (["cc", "clang"], "", "cc"), (["clang"], None, "clang"), ([], "mycc", None)],
)  # fmt: skip
def test_the_compiler_is_cc_then_gcc_cc_clang(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, present: list[str], cc_env, want
) -> None:
    for name in present:
        fake_compiler(tmp_path, "exit 0\n", name=name)
    monkeypatch.setenv("PATH", str(tmp_path))
    if cc_env is None:
        monkeypatch.delenv("CC", raising=False)
    else:
        monkeypatch.setenv("CC", cc_env)
    found = selfcheck.find_compiler()
    assert found == (None if want is None else str(tmp_path / want))
