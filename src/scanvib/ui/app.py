"""The design page: layout, callbacks and the background runs (one :class:`DesignPage` a session).

Every control change composes the configuration (:func:`scanvib.ui.state.compose`).
A bad value shows the command line's one-line message in the error box and puts
the controls back to the last good state, which stays on screen. A good one
redraws the analysis views at once (:func:`scanvib.ui.live.live_analysis`,
milliseconds; the time it took is on the page) and hands the simulation and
``analyze``'s orbit limit-cycle search to a worker thread with a generation
number, which runs them in a worker process when the server gives a pool
(:func:`scanvib.ui.server.worker_pool`): a result whose generation is no longer
the newest is dropped, so a newer slider move always supersedes a stale run.
A run that fails (a refused setting, a divergence, a worker process that
stopped and was replaced: :mod:`scanvib.ui.pool`) shows its one line in the
status and clears the traces, so no curve of an older design stays on screen.
The buttons: "save design" (the TOML ``simulate --config`` takes), "export C"
(``export-c``'s folder as a zip), "compare" (the suite's table, in a second worker).

Texts that may hold a user's words (the uploaded file's name, error messages) are
plain text panes, never Markdown, so no name can add markup or script to the page.
Elements carry stable CSS classes for tests and scripts: ``sv-<name>`` (e.g.
``sv-beta``, ``sv-dominant``, ``sv-error``).
"""

from __future__ import annotations

import dataclasses
import io
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import Executor
from functools import partial
from typing import Any

import panel as pn

from scanvib.config.params import PRESETS, DesignParams
from scanvib.errors import ScanvibError
from scanvib.ui import actions, live, views
from scanvib.ui.pool import STOPPED, WorkerStoppedError
from scanvib.ui.state import (
    KINDS,
    SENSOR_PRESETS,
    Choice,
    Composed,
    Rig,
    compose,
    design_toml,
    error_line,
    rig_from_preset,
    rig_from_upload,
    scenario_names,
)

__all__ = ["GAIN_RANGES", "WEIGHT_RANGES", "DesignPage", "Worker", "make_page"]

#: Slider ranges of α [1/s], β [1/s], T [s] (``scanvib tune``'s search ranges).
GAIN_RANGES = {"alpha": (0.0, 200.0, 0.5), "beta": (5.0, 400.0, 1.0), "T": (0.01, 1.0, 0.005)}
#: Slider ranges and labels of the ``[design]`` weights (units: ``DesignParams``).
WEIGHT_RANGES = {
    "ref_omega": (0.1, 10.0, 0.01, "ω_r [rad/s]"),
    "speed_bandwidth": (0.5, 30.0, 0.05, "ω_c [rad/s]"),
    "damping": (-1.0, 2.0, 0.005, "K_v [input·s/m]"),
    "centring": (0.0, 400.0, 1.0, "K_x [input/m]"),
    "estimator_time": (0.005, 0.5, 0.001, "T_est [s]"),
}
#: The error box: the one-line message, as a red box.
_ERROR_STYLE = {"color": "#842029", "background": "#f8d7da", "border": "1px solid #f5c2c7",
                "border-radius": "4px", "padding": "0 8px", "white-space": "pre-wrap"}  # fmt: skip
_GAIN_LABELS = {"alpha": "α [1/s]", "beta": "β [1/s]", "T": "T [s]"}


def _attempt(job: Callable[..., Any], *args: Any, **kwargs: Any) -> tuple[Any, str | None]:
    """``job(*args, **kwargs)`` and None, or None and its one-line message.

    A scanvib error reads as the command line prints it, a worker process that stopped as
    :data:`scanvib.ui.pool.STOPPED`, any other exception (a bug) as the command line's
    internal-error line; the page's workers live on either way.
    """
    try:
        return job(*args, **kwargs), None
    except ScanvibError as exc:
        return None, error_line(exc)
    except WorkerStoppedError as exc:  # the pool was replaced: the next run works
        return None, str(exc)
    except Exception as exc:
        return None, f"scanvib: internal error: {type(exc).__name__}: {exc}"


def _slider(key: str, lo: float, hi: float, step: float, label: str, value: float) -> Any:
    return pn.widgets.EditableFloatSlider(
        name=label, start=lo, end=hi, step=step, value=float(value), css_classes=[f"sv-{key}"],
        format="0[.][0000]", sizing_mode="stretch_width",
    )  # fmt: skip


class Worker:
    """One daemon thread that runs jobs in order (Ctrl-C never waits for a run to end)."""

    def __init__(self, name: str) -> None:
        self._jobs: queue.SimpleQueue[tuple[Callable[..., None], tuple[Any, ...]] | None] = (
            queue.SimpleQueue()
        )
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[..., None], *args: Any) -> None:
        """Run ``job(*args)`` after the jobs before it."""
        self._jobs.put((job, args))

    def idle(self, timeout: float | None = None) -> bool:
        """Wait until the jobs queued so far are done (False: ``timeout`` s passed first)."""
        done = threading.Event()
        self.submit(done.set)
        return done.wait(timeout)

    def close(self) -> None:
        """End the thread after the jobs queued so far."""
        self._jobs.put(None)

    def _loop(self) -> None:
        while (item := self._jobs.get()) is not None:
            job, args = item
            job(*args)


class DesignPage:
    """One session's page over ``rig`` (see the module docstring); :attr:`layout` is served."""

    def __init__(self, rig: Rig, pool: Executor | None = None) -> None:
        self.rig = rig
        self.pool = pool  # worker processes for the runs (None: the worker threads run them)
        self.generation = 0  # of the newest simulation asked for
        self.compare_generation = 0
        self.dropped = 0  # stale results dropped
        self.shown: Composed | None = None  # the design whose run is on the page
        self.run: live.Run | None = None  # that run (None: none on the page)
        self.timings: list[float] = []  # wall seconds per analysis update
        self.cpu_timings: list[float] = []  # the page thread's CPU seconds of each (no waiting)
        self._busy = False  # while the controls are set by the page itself
        self._sim = Worker("scanvib-ui-sim")
        self._cmp = Worker("scanvib-ui-compare")
        choice = Choice.of(rig.config)
        self.done: Composed = compose(rig, choice)
        self._build(choice)
        self._refresh(self.done, run=True)

    # --- layout -------------------------------------------------------------------------
    def _build(self, choice: Choice) -> None:
        w = pn.widgets
        self.preset = w.Select(label="rig preset", options=sorted(PRESETS), value=self.rig.preset,
                               css_classes=["sv-preset"])  # fmt: skip
        self.upload = w.FileInput(accept=".toml", multiple=False, css_classes=["sv-upload"])
        self.rig_name = pn.pane.Str(f"rig: {self.rig.name}", css_classes=["sv-rig"])
        self.kind = w.Select(label="controller", options=list(KINDS), value=choice.kind,
                             css_classes=["sv-kind"])  # fmt: skip
        self.gains = {k: _slider(k, *GAIN_RANGES[k], _GAIN_LABELS[k], getattr(choice, k))
                      for k in GAIN_RANGES}  # fmt: skip
        weights = choice.weights or self.done.config.design
        self.weights = {k: _slider(k, lo, hi, step, label, getattr(weights, k))
                        for k, (lo, hi, step, label) in WEIGHT_RANGES.items()}  # fmt: skip
        self.rate = _slider("rate", 0.0, 5000.0, 50.0, "sample rate [Hz] (0: continuous)",
                            choice.sample_rate)  # fmt: skip
        self.sensors = w.Select(label="sensors", options=list(SENSOR_PRESETS), value="rig",
                                css_classes=["sv-sensors"])  # fmt: skip
        self.scenario = w.Select(label="scenario", options=scenario_names(),
                                 value=choice.scenario, css_classes=["sv-scenario"])  # fmt: skip
        self.duration = w.TextInput(label="duration [s]", value=f"{float(choice.duration):g}",
                                    css_classes=["sv-duration"])  # fmt: skip
        self.save = w.FileDownload(callback=self._save_file, filename="design.toml",
                                   label="save design", css_classes=["sv-save"])  # fmt: skip
        self.export = w.FileDownload(callback=self._export_file, filename="scanvib_ctrl.zip",
                                     label="export C", css_classes=["sv-export"])  # fmt: skip
        self.compare = w.Button(label="compare", css_classes=["sv-compare"])
        # plain text, never Markdown or HTML: a message may quote a user's file name
        self.error = pn.pane.Str("", visible=False, css_classes=["sv-error"], styles=_ERROR_STYLE)
        self.analysis_text = pn.pane.Markdown("", css_classes=["sv-analysis"])
        self.dominant = pn.pane.Str("", css_classes=["sv-dominant"])
        self.timing = pn.pane.Str("", css_classes=["sv-timing"])
        self.progress = pn.indicators.Progress(active=False, value=0, max=100, width=200,
                                               css_classes=["sv-progress"])  # fmt: skip
        self.status = pn.pane.Str("", css_classes=["sv-status"])
        self.metrics = pn.pane.Markdown("", css_classes=["sv-metrics"])
        self.compare_out = pn.pane.Markdown("", css_classes=["sv-compare-table"])
        self.figs = views.make_figures()
        for widget in (self.kind, self.sensors, self.scenario, self.duration, self.rate,
                       *self.gains.values(), *self.weights.values()):  # fmt: skip
            widget.param.watch(self._changed, "value")
        self.preset.param.watch(self._new_preset, "value")
        self.upload.param.watch(self._uploaded, "value")
        self.compare.on_click(self._start_compare)
        self.weight_box = pn.Column("**[design] weights** (rig)", *self.weights.values())
        side = pn.Column(
            "### Rig", self.preset, "or a TOML file (≤ 256 kB):", self.upload, self.rig_name,
            "### Controller", self.kind, *self.gains.values(), self.weight_box, self.rate,
            self.sensors, "### Scan", self.scenario, self.duration,
            pn.Row(self.save, self.export), self.compare, width=330,
        )  # fmt: skip
        f = self.figs
        main = pn.Column(
            self.error,
            pn.Row(pn.pane.Bokeh(f.s_plane), pn.pane.Bokeh(f.z_plane), sizing_mode="stretch_width"),
            self.dominant, self.analysis_text, self.timing,
            pn.Row(self.progress, self.status),
            pn.Row(pn.pane.Bokeh(f.rel_acc), pn.pane.Bokeh(f.drive_vel),
                   sizing_mode="stretch_width"),
            pn.Row(pn.pane.Bokeh(f.spectrum), self.metrics, sizing_mode="stretch_width"),
            self.compare_out, sizing_mode="stretch_width",
        )  # fmt: skip
        self.layout = pn.Row(side, main, sizing_mode="stretch_width")
        title = "## scanvib: design page: move a gain, see the rig respond"
        self.view = pn.Column(title, self.layout, sizing_mode="stretch_width")
        self._show_kind(choice.kind)

    # --- choices ------------------------------------------------------------------------
    def choice(self) -> Choice:
        """The choices the controls show now."""
        weights = None
        if self.kind.value == "rig":
            weights = DesignParams(**{k: s.value for k, s in self.weights.items()})
        g = self.gains
        return Choice(self.kind.value, g["alpha"].value, g["beta"].value, g["T"].value, weights,
                      self.rate.value, self.sensors.value, self.scenario.value,
                      self.duration.value)  # fmt: skip

    def _set_controls(self, choice: Choice) -> None:
        """Show ``choice`` on the controls without reacting to it."""
        self._busy = True
        try:
            self.kind.value = choice.kind
            for key, slider in self.gains.items():
                slider.value = float(getattr(choice, key))
            weights = choice.weights or self.done.config.design
            for key, slider in self.weights.items():
                slider.value = float(getattr(weights, key))
            self.rate.value = float(choice.sample_rate)
            self.sensors.value = choice.sensors
            self.scenario.value = choice.scenario
            self.duration.value = f"{float(choice.duration):g}"
            self._show_kind(choice.kind)
        finally:
            self._busy = False

    def _show_kind(self, kind: str) -> None:
        self.weight_box.visible = kind == "rig"
        for slider in self.gains.values():
            slider.visible = kind != "rig"

    def _show_error(self, exc: Exception) -> None:
        self.error.object = error_line(exc)
        self.error.visible = True

    def _fail(self, exc: Exception) -> None:
        self._show_error(exc)
        self._set_controls(self.done.choice)  # the last good state stays

    def _changed(self, _event: Any = None) -> None:
        if self._busy:
            return
        start = (time.perf_counter(), time.thread_time())
        try:
            choice = self.choice()
            if choice.kind == "rig" and self.done.choice.kind != "rig":
                choice = choice._replace(weights=None)  # the rule's weights first
            done = compose(self.rig, choice)
        except (ScanvibError, TypeError) as exc:
            self._fail(exc)
            return
        self._refresh(done, run=True, start=start)
        if done.choice.weights is None and done.choice.kind == "rig":
            self._set_controls(done.choice)

    def _new_preset(self, event: Any) -> None:
        if not self._busy:
            self._new_rig(lambda: rig_from_preset(event.new))

    def _uploaded(self, event: Any) -> None:
        if event.new is not None:
            self._new_rig(lambda: rig_from_upload(self.upload.filename or "", event.new,
                                                  self.preset.value))  # fmt: skip

    def _new_rig(self, make: Callable[[], Rig]) -> None:
        try:
            rig = make()
            choice = Choice.of(rig.config)._replace(scenario=self.scenario.value)
            done = compose(rig, choice)
        except ScanvibError as exc:
            self._show_error(exc)
            self._busy = True
            self.preset.value = self.rig.preset
            self._busy = False
            return
        self.rig = rig
        self.rig_name.object = f"rig: {rig.name}"
        self._refresh(done, run=True)
        self._set_controls(choice)

    # --- views --------------------------------------------------------------------------
    def _refresh(self, done: Composed, run: bool, start: tuple[float, float] | None = None) -> None:
        """Show ``done``'s analysis (timed from ``start``, the control's change) and run it."""
        start = (time.perf_counter(), time.thread_time()) if start is None else start
        try:
            analysis = live.live_analysis(done, cycle=None)
        except ScanvibError as exc:
            self._fail(exc)
            return
        self.done = done
        self.error.object, self.error.visible = "", False
        self.analysis = analysis
        # Bokeh models change under the document lock: on the next tick in a session.
        self._later(pn.state.curdoc, partial(views.show_analysis, self.figs, analysis))
        self.dominant.object = views.dominant_line(analysis)
        self.analysis_text.object = "\n\n".join(views.analysis_lines(analysis)[1:])
        self.save.disabled = self.export.disabled = not done.own
        elapsed = time.perf_counter() - start[0]
        self.timings.append(elapsed)
        self.cpu_timings.append(time.thread_time() - start[1])
        self.timing.object = f"analysis #{len(self.timings)} updated in {1e3 * elapsed:.0f} ms"
        if run:
            self._start_run(done)

    def _start_run(self, done: Composed) -> None:
        self.generation += 1
        gen = self.generation
        self.progress.active = True
        self.status.object = (
            f"simulating {done.scenario.name}, {done.config.simulation.duration:g} s"
        )
        doc = pn.state.curdoc
        self._sim.submit(self._run_job, gen, done, doc)

    def _run_job(self, gen: int, done: Composed, doc: Any) -> None:
        """The worker: ``analyze``'s limit cycle, then the runs; each result posted back."""
        for step in (live.limit_cycle, live.run_simulation):
            if gen != self.generation:
                return  # superseded: a newer move asked for another run
            outcome, failed = _attempt(self._call, step, done)
            cycle = step is live.limit_cycle
            self._later(doc, partial(self._posted, gen, done, cycle, outcome, failed))
            if failed == STOPPED:
                return  # the worker stopped: the page says so and waits for the next move

    def _call(self, job: Callable[..., Any], *args: Any) -> Any:
        """``job(*args)``, in a worker process if there is a pool (numba holds the GIL while it
        runs, so a run in this process would hold up the page's thread)."""
        if self.pool is None:
            return job(*args)
        return self.pool.submit(job, *args).result()

    @staticmethod
    def _later(doc: Any, callback: Callable[[], None]) -> None:
        if doc is None or doc.session_context is None:
            callback()  # no server (a test): call it here
        else:
            doc.add_next_tick_callback(callback)

    def _posted(
        self, gen: int, done: Composed, cycle: bool, outcome: Any, failed: str | None = None
    ) -> None:
        """A worker's result (or its one-line ``failed`` message), on the page's thread: shown
        if still the newest, else dropped."""
        if gen != self.generation:
            self.dropped += 1
            return
        if failed is not None:
            self.progress.active = False
            self.status.object = failed
            if not cycle or failed == STOPPED:  # no run of this design: no stale traces either
                self.run, self.shown = None, None
                views.clear_run(self.figs)
                self.metrics.object = ""
        elif cycle:
            self.analysis = dataclasses.replace(self.analysis, limit_cycle=outcome)
            self.analysis_text.object = "\n\n".join(views.analysis_lines(self.analysis)[1:])
        else:
            self.progress.active = False
            self.run, self.shown = outcome, done
            views.show_run(self.figs, outcome)
            self.metrics.object = views.metrics_markdown(outcome)
            self.status.object = (
                f"done: {done.scenario.name}, {done.config.simulation.duration:g} s"
            )

    # --- buttons ------------------------------------------------------------------------
    def _save_file(self) -> io.BytesIO:
        try:
            return io.BytesIO(design_toml(self.done).encode("utf-8"))
        except ScanvibError as exc:
            self._fail(exc)
            return io.BytesIO(b"")

    def _export_file(self) -> io.BytesIO:
        try:
            return io.BytesIO(actions.export_zip(self.done))
        except ScanvibError as exc:
            self._fail(exc)
            return io.BytesIO(b"")

    def _start_compare(self, _event: Any = None) -> None:
        self.compare_generation += 1
        gen, done, doc = self.compare_generation, self.done, pn.state.curdoc
        self.compare_out.object = "comparing every method on the suite ..."

        def note(text: str) -> None:
            self._later(doc, partial(self._compare_note, gen, text))

        def job() -> None:
            if self.pool is None:
                table, failed = _attempt(actions.compare_table, done, progress=note)
            else:  # no notes from another process
                table, failed = _attempt(self._call, actions.compare_table, done)
            self._later(doc, partial(self._compare_note, gen, failed or table))

        self._cmp.submit(job)

    def _compare_note(self, gen: int, text: str) -> None:
        if gen == self.compare_generation:
            self.compare_out.object = text

    def close(self) -> None:
        """Stop the workers (a session ended)."""
        self.generation += 1  # whatever still runs is stale
        for worker in (self._sim, self._cmp):
            worker.close()


def make_page(rig: Rig | None = None, pool: Executor | None = None) -> DesignPage:
    """The page of one session over ``rig`` (default: the ``mems`` preset's); serve its ``view``.

    ``pool``: the worker processes that run the simulations (see :meth:`DesignPage._call`).
    """
    page = DesignPage(rig or rig_from_preset("mems"), pool)
    if pn.state.curdoc is not None and pn.state.curdoc.session_context is not None:
        pn.state.on_session_destroyed(lambda _ctx: page.close())
    return page
