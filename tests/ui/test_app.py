"""The page's callbacks without a browser: last good state, generations, stale runs dropped."""

from __future__ import annotations

import pytest

pytest.importorskip("panel")

from scanvib.ui.app import DesignPage, Worker
from scanvib.ui.state import rig_from_preset


@pytest.fixture
def page():
    p = DesignPage(rig_from_preset("mems"))
    p.duration.value = "3"
    assert p._sim.idle(120)
    yield p
    p.close()


def test_newer_moves_supersede_stale_runs(page: DesignPage) -> None:
    first = page.generation
    for beta in (100.0, 110.0, 120.0):  # three moves, faster than one run
        page.gains["beta"].value = beta
    assert page.generation == first + 3
    assert page._sim.idle(120)
    assert page.shown is not None and page.shown.choice.beta == 120.0  # only the newest shows
    assert page.run.design.metrics is not None and not page.progress.active
    # a result of an older generation arriving late is dropped, the page unchanged
    shown, dropped = page.shown, page.dropped
    page._posted(first + 1, shown, False, page.run)
    assert page.dropped == dropped + 1 and page.shown is shown


def test_bad_value_keeps_the_last_good_state(page: DesignPage) -> None:
    page.gains["T"].value = 0.2
    good, dominant = page.done, page.dominant.object
    page.duration.value = "-1"
    assert page.error.visible
    assert page.error.object == (
        "scanvib: error: simulation.duration = -1.0 is out of range; allowed: a finite number > 0"
    )
    assert page.done is good and page.duration.value == "3" and page.dominant.object == dominant
    page.gains["beta"].value = 150.0  # the next good value clears the error
    assert not page.error.visible and page.done.choice.beta == 150.0


def test_rig_kind_shows_the_designed_weights(page: DesignPage) -> None:
    page.kind.value = "rig"
    assert page.weight_box.visible and not page.gains["beta"].visible
    assert page.done.config.controller.kind == "rig"
    assert page.weights["damping"].value == page.done.config.design.damping
    page.weights["damping"].value = 0.5  # a weight of the user's
    assert page.done.config.design.damping == 0.5
    page.kind.value = "pi_ei"
    assert page.save.disabled and page.export.disabled


def test_worker_runs_jobs_in_order() -> None:
    seen: list[int] = []
    w = Worker("test")
    for k in range(5):
        w.submit(seen.append, k)
    assert w.idle(5) and seen == [0, 1, 2, 3, 4]
    w.close()
