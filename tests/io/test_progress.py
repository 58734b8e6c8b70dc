"""Progress bars (scanvib.io.progress): on a terminal outside CI only, on stderr only."""

from __future__ import annotations

import io

import pytest

from scanvib.io.progress import progress_bar, steps, wants_progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_bar_is_drawn_on_a_terminal_outside_ci_only(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    assert wants_progress(None, Terminal()) and not wants_progress(None, io.StringIO())
    monkeypatch.setenv("CI", "true")
    assert not wants_progress(None, Terminal())
    assert wants_progress(True, io.StringIO()) and not wants_progress(False, Terminal())


def test_forced_on_into_a_buffer_the_bar_text_appears() -> None:
    buffer = io.StringIO()
    with progress_bar(5, "runs", enabled=True, file=buffer, leave=True) as bar:
        bar.update(5)
    text = buffer.getvalue()
    assert "runs: 100%" in text and "5/5" in text and text.endswith("\n")


def test_auto_under_pytest_writes_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with steps(3, "study") as job:
        for name in ("a", "b", "c"):
            job.begin(name)
            job.done()
    with progress_bar(3, "runs") as bar:
        bar.update(3)
    out, err = capsys.readouterr()
    assert out == "" and err == ""  # captured stderr is not a terminal


def test_forced_steps_name_the_step_on_stderr_not_stdout(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with steps(2, "study", True) as job:
        job.begin("run beta_5")
        job.done()
        job.begin("run beta_10")
        job.done()
    out, err = capsys.readouterr()
    assert out == ""
    assert "study:   0%|" in err and ", run beta_5]" in err and ", run beta_10]" in err
    assert err.endswith("\r")  # erased when done: the command's own lines follow


def test_a_callable_gets_the_messages_instead_of_a_bar(
    capsys: pytest.CaptureFixture[str],
) -> None:
    said: list[str] = []
    with steps(2, "study", said.append) as job:
        job.begin("nominal run")
        job.done()
        job.begin("8 runs on 2 processes")
        job.done(8)
    assert said == ["nominal run", "8 runs on 2 processes"]
    assert capsys.readouterr().err == ""
