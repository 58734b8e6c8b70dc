"""The page's callbacks without a browser: last good state, generations, stale runs dropped."""

from __future__ import annotations

import dataclasses
import os
import signal
import time

import psutil
import pytest

pytest.importorskip("panel")

from scanvib.config.sources import apply
from scanvib.errors import RunRefusedError
from scanvib.ui.app import DesignPage, Worker
from scanvib.ui.pool import STOPPED
from scanvib.ui.state import error_line, rig_from_preset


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


# --- the page over worker processes (issue 23, class 11) ---------------------------------------


@pytest.fixture(scope="module")
def pool():
    from scanvib.ui.server import worker_pool

    p = worker_pool()
    yield p
    p.shutdown(wait=True, cancel_futures=True)


@pytest.fixture
def pooled(pool):
    rig = rig_from_preset("mems")
    short = dataclasses.replace(rig, config=apply(rig.config, {"simulation": {"duration": 3.0}}))
    p = DesignPage(short, pool)  # 3 s scans from the first run on
    assert p._sim.idle(180)
    assert p.status.object.startswith("done: "), p.status.object
    yield p
    p.close()


def test_a_refused_run_crosses_the_pool_and_the_next_move_works(pooled: DesignPage, pool) -> None:
    from scanvib.sim.simulate import simulate

    pooled.gains["beta"].value = 10_000_000.0  # typed into β: refused by the run's preflight
    assert pooled._sim.idle(120)
    with pytest.raises(RunRefusedError) as caught:  # the library's own refusal, in this process
        simulate(pooled.done.config)
    assert pooled.status.object == error_line(caught.value)
    assert "BrokenProcessPool" not in pooled.status.object and pool.restarts == 0
    assert pooled.run is None and len(pooled.figs.runs.data["t"]) == 0  # no stale traces
    assert pooled.metrics.object == ""
    pooled.gains["beta"].value = 120.0
    assert pooled._sim.idle(120)
    assert pooled.status.object == "done: flat, 3 s" and pooled.shown.choice.beta == 120.0
    assert len(pooled.figs.runs.data["t"]) > 0


def test_a_killed_worker_is_said_and_the_next_run_works(pooled: DesignPage, pool) -> None:
    pid = pool.submit(os.getpid).result(timeout=60)
    os.kill(pid, signal.SIGKILL)
    while psutil.pid_exists(pid) and psutil.Process(pid).status() != psutil.STATUS_ZOMBIE:
        time.sleep(0.05)
    restarts = pool.restarts
    pooled.gains["beta"].value = 130.0
    assert pooled._sim.idle(120)
    assert pooled.status.object == STOPPED  # the status says so, no BrokenProcessPool
    assert pooled.run is None and len(pooled.figs.runs.data["t"]) == 0
    assert pool.restarts == restarts + 1
    pooled.gains["beta"].value = 140.0  # run again: on the new workers
    assert pooled._sim.idle(180)
    assert pooled.status.object == "done: flat, 3 s" and pooled.shown.choice.beta == 140.0
