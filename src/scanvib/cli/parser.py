"""The argument parser of the ``scanvib`` command (the CLI reference is generated from it)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from scanvib.cli import rig, runs, studies, ui
from scanvib.cli.common import Parser, add_parameter_flags
from scanvib.errors import ConfigError
from scanvib.gateway.text import printable
from scanvib.version import __version__

__all__ = ["PATH_OPTIONS", "TextParser", "add_scenario_flags", "build_parser", "check_argv",
           "path_text"]  # fmt: skip

#: The arguments that name a file or folder (their ``dest``); an empty one is refused.
PATH_OPTIONS = ("config", "out", "log", "input", "json", "samples", "scenario_dir", "report",
                "logs")  # fmt: skip


class TextParser(Parser):
    """:class:`~scanvib.cli.common.Parser` whose one-line errors escape control characters.

    argparse quotes some arguments raw (``unrecognized arguments: ...``), so a
    token with ESC or CR would reach the terminal as it is.

    Examples
    --------
    >>> import contextlib, io
    >>> err = io.StringIO()
    >>> with contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):
    ...     TextParser(prog="scanvib").parse_args(["\\x1b[2J"])
    >>> err.getvalue()
    'scanvib: error: unrecognized arguments: \\\\x1b[2J\\n'
    """

    def error(self, message: str) -> NoReturn:
        super().error(printable(message))


def path_text(what: str) -> Callable[[str], str]:
    """The argparse ``type`` of a path argument: any text but the empty one.

    ``Path("")`` is the current folder, so an empty ``--scenarios ''`` would
    silently read ``.``: it is refused while the command line is parsed.

    Examples
    --------
    >>> path_text("a folder name")("runs")
    'runs'
    >>> path_text("a folder name")("")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: '' is empty; allowed: a folder name
    """

    def check(text: str) -> str:
        if text == "":
            raise argparse.ArgumentTypeError(f"'' is empty; allowed: {what}")
        return text

    check.__name__ = "path"
    return check


def _mark_paths(parser: argparse.ArgumentParser) -> None:
    """Give every path argument of ``parser`` the type :func:`path_text`."""
    for action in parser._actions:  # argparse's list of a parser's arguments
        if action.dest in PATH_OPTIONS and action.type is None:
            folder = str(action.metavar or "").upper() == "DIR"
            action.type = path_text("a folder name" if folder else "a file name")


def check_argv(argv: Sequence[str]) -> None:
    """Refuse a command-line argument that is not valid UTF-8 (one line naming its option).

    Python decodes such bytes to lone surrogates (``surrogateescape``), which
    no UTF-8 text (a sidecar, a report, the terminal) can hold; the command
    line must be text.

    Raises
    ------
    ConfigError
        Naming the option (or the argument's position) and the bytes, escaped.

    Examples
    --------
    >>> check_argv(["simulate", "--out", "ü.csv"])
    >>> check_argv(["simulate", "--out", "\\udcff.csv"])
    Traceback (most recent call last):
    ...
    scanvib.errors.ConfigError: --out '\\xff.csv' is not valid UTF-8; allowed: ...
    """
    for i, token in enumerate(argv):
        try:
            token.encode("utf-8")
        except UnicodeEncodeError:
            shown = printable(os.fsencode(token).decode("utf-8", "backslashreplace"))
            if token.startswith("--") and "=" in token:
                name, _, value = token.partition("=")
                shown = printable(os.fsencode(value).decode("utf-8", "backslashreplace"))
                where = printable(os.fsencode(name).decode("utf-8", "backslashreplace"))
            elif i > 0 and argv[i - 1].startswith("-") and not token.startswith("-"):
                where = printable(argv[i - 1])
            else:
                where = f"argument {i + 1}"
            raise ConfigError(
                f"{where} '{shown}' is not valid UTF-8; allowed: names and values in UTF-8 "
                "(the command line is text)"
            ) from None


def add_scenario_flags(p: argparse.ArgumentParser, verb: str) -> None:
    """``--scenario NAME`` (repeatable) and ``--scenarios DIR``: which of the long-scan suite."""
    p.add_argument(
        "--scenario", dest="scenarios", action="append", metavar="NAME",
        help=f"{verb} this scenario only (repeatable; default: all)",
    )  # fmt: skip
    p.add_argument(
        "--scenarios", dest="scenario_dir", metavar="DIR",
        help="also the scenario files DIR/*.toml (format: scanvib.suite)",
    )  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``scanvib`` command."""
    parser = TextParser(
        prog="scanvib",
        description="Oscillation suppression for contact-scanning probes (Wang, Shu & Wang 2024).",
    )
    parser.add_argument("--version", action="version", version=f"scanvib {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=TextParser)

    def command(
        name: str, handler: Callable[[argparse.Namespace], int], doc: str, preset: str = "paper"
    ) -> Any:
        p = sub.add_parser(name, help=doc, description=doc)
        add_parameter_flags(p, preset)
        p.set_defaults(handler=handler)
        return p

    command("config", runs.cmd_config, "print the full configuration as TOML")
    p = command("simulate", runs.cmd_simulate, "simulate one run and print its metrics as JSON")
    p.add_argument("--out", metavar="FILE.csv", help="write the samples (and FILE.json sidecar)")
    p.add_argument("--log", metavar="FILE.csv", help="write the sensor log of a sampled run")
    p.add_argument(
        "--input", metavar="FILE.csv", help="with --controller open-loop: play this t,u input"
    )
    p = command("paper", runs.cmd_paper, "reproduce Section 4: figures, metrics.csv, report.md")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p = command("analyze", runs.cmd_analyze, "linear stability analysis: poles, margins, Theorem 1")
    p.add_argument(
        "--json", metavar="FILE", help="write the analysis JSON (default: DIR/analysis.json)"
    )
    p.add_argument("--out", metavar="DIR", help="also write maps, Bode plots and analysis.md")
    for name, unit in (("alpha", "1/s"), ("T", "s"), ("beta", "1/s")):
        p.add_argument(
            f"--{name}-grid",
            metavar="START:STOP:COUNT[:log]",
            help=f"{name} axis of the stability maps [{unit}]",
        )
    p.add_argument("--beta-range", metavar="START:STOP", help="Theorem 1 search range for β [1/s]")
    p.add_argument("--q-beta", metavar="Q", help="Q_β: q (q·I) or 2 diagonal entries")
    p.add_argument("--q-z", metavar="Q", help="Q_z: q (q·I) or 4 diagonal entries")
    p.add_argument(
        "--limit-cycle",
        choices=("orbit", "df", "off"),
        help="dead-zone limit cycle: describing function + orbit search (default, < ~1 s), "
        "describing function only, or off (Eq. 17 and passive designs)",
    )
    p = command(
        "sweep", runs.cmd_sweep, "simulate a grid or sample table; one CSV/Parquet row per run"
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=START:STOP:COUNT|KEY=V1,V2,...",
        help="an axis over a --set key (repeatable; Cartesian product, last fastest)",
    )
    p.add_argument("--samples", metavar="FILE.csv", help="runs as table rows (header = keys)")
    p.add_argument("--out", required=True, metavar="FILE.csv|FILE.parquet", help="result table")
    p.add_argument("--chunk-size", type=int, default=1000, metavar="N", help="runs per chunk")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on this dask.distributed scheduler")
    p.add_argument("--workers", type=int, metavar="N", help="run on a local Dask cluster")
    p.add_argument(
        "--connect-timeout", type=float, default=10.0, metavar="S", help="Dask connect timeout"
    )
    p = command(
        "tune",
        runs.cmd_tune,
        "search the paper's gains or the rig design's weights on the long-scan suite "
        "(default: every scenario, 4 seeds, 30 s scans, MEMS sensors, 1 kHz, |u| <= 0.3)",
        preset="mems",
    )
    p.add_argument("--out", required=True, metavar="FILE.toml", help="the chosen design")
    p.add_argument(
        "--family", choices=("paper", "rig"),
        help="tune alpha, beta, T (paper) or the [design] weights (rig); default: rig if "
        "controller.kind = rig, else paper",
    )  # fmt: skip
    add_scenario_flags(p, "measure on")
    p.add_argument(
        "--seeds", type=int, default=4, metavar="N", help="seeds per scenario (default 4)"
    )
    p.add_argument("--u-max", type=float, metavar="U", help="limit on max |u| [input units]")
    p.add_argument(
        "--speed-error", type=float, metavar="V",
        help="limit on speed_error_rms [m/s] (default: 2%% of V_d)",
    )  # fmt: skip
    p.add_argument("--pole-rate", type=float, metavar="R", help="slowest pole Re <= -R [1/s]")
    p.add_argument(
        "--perturb",
        action="append",
        default=[],
        metavar="plant.KEY=VALUE|*FACTOR,...",
        help="also run every scenario on this perturbed plant (repeatable; worst case)",
    )
    for name in ("alpha", "beta", "T"):
        lo, hi = {"alpha": (0, 200), "beta": (5, 400), "T": (0.01, 1)}[name]
        p.add_argument(
            f"--{name}-range", metavar="LO:HI",
            help=f"--family paper: search range (default {lo}:{hi})",
        )  # fmt: skip
    p.add_argument(
        "--range", dest="ranges", action="append", default=[], metavar="KEY=LO:HI",
        help="search range of a tuned key, e.g. design.damping=-1:2 (repeatable)",
    )  # fmt: skip
    p.add_argument(
        "--starts", type=int, default=8, metavar="N", help="random first candidates (default 8)"
    )
    p.add_argument(
        "--maxiter",
        type=int,
        default=40,
        metavar="N",
        help="Nelder-Mead evaluations per start (40)",
    )
    p.add_argument(
        "--confirm", type=int, default=8, metavar="N",
        help="judge the start and the 5 best again on N more seeds; pick there (default 8; 0: off)",
    )  # fmt: skip
    p.add_argument("--report", metavar="FILE.json", help="also write the search report")
    p = command(
        "experiment",
        studies.cmd_experiment,
        "Section 5 in simulation (default preset: mems)",
        preset="mems",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--seeds", type=int, default=10, metavar="K", help="plates of the seed spread")
    p = command(
        "robustness",
        studies.cmd_robustness,
        "Monte Carlo over plant mismatch on the suite's rough scenario (mems, 30 s scans)",
        preset="mems",
    )
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    p.add_argument("--runs", type=int, default=300, metavar="N", help="number of runs")
    p.add_argument("--spread", type=float, default=0.3, metavar="S", help="± relative spread")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the draws")
    p.add_argument("--workers", type=int, metavar="N", help="numba threads (default: all cores)")
    p = command(
        "compare",
        studies.cmd_compare,
        "every method on the long-scan suite: table, plots, advice (default: 30 s scans, "
        "MEMS sensors, 1 kHz, |u| <= 0.3)",
        preset="mems",
    )
    p.add_argument("--out", metavar="DIR", help="output folder (required unless --list)")
    p.add_argument("--list", action="store_true",
                   help="print the scenarios (name, duration, description) and exit")  # fmt: skip
    add_scenario_flags(p, "run")
    p.add_argument(
        "--method", dest="methods", action="append", metavar="NAME",
        help="run only this method (repeatable; default: all)",
    )  # fmt: skip
    p = command(
        "export-c",
        studies.cmd_export_c,
        "the sampled controller as C99 with test vectors",
        preset="mems",
    )
    p.add_argument("--sample-rate", metavar="HZ", help="controller rate (default: the config's)")
    p.add_argument("--out", metavar="DIR", required=True, help="output folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--float64", dest="precision", action="store_const", const="float64",
                   help="double precision (default)")  # fmt: skip
    g.add_argument("--float32", dest="precision", action="store_const", const="float32",
                   help="single precision (e.g. a Cortex-M4F)")  # fmt: skip
    p.set_defaults(precision="float64")
    p = command(
        "testplan",
        rig.cmd_testplan,
        "write an excitation input t,u to identify a rig (--duration: its length, default 30 s)",
    )
    p.add_argument("--out", required=True, metavar="FILE.csv", help="the plan (and FILE.json)")
    p.add_argument("--u-max", type=float, required=True, metavar="U", help="largest |u|")
    p.add_argument("--speed-max", type=float, required=True, metavar="V", help="largest speed")
    p.add_argument("--rate", type=float, metavar="HZ", help="sample rate (default: controller's)")
    p.add_argument("--band", metavar="F1:F2", help="chirp band [Hz] (default 1:40)")
    p.add_argument(
        "--acc-max", type=float, default=1.0, metavar="A", help="chirp/PRBS drive acc. [m/s²]"
    )
    p = command(
        "design",
        rig.cmd_design,
        "design the rig controller for a rig; write it as a complete configuration "
        "(default rig: the long-scan suite's: mems, 1 kHz, |u| <= 0.3)",
        preset="mems",
    )
    p.add_argument("--out", metavar="FILE.toml", required=True, help="the designed configuration")
    p = command("identify", rig.cmd_identify, "fit the plant to rig logs; write a params TOML")
    p.add_argument(
        "logs", nargs="+", metavar="LOG.csv", help="rig logs (scanvib.identify.logs format)"
    )
    p.add_argument("--out", required=True, metavar="FILE.toml", help="config with the plant")
    p.add_argument("--report", metavar="DIR", help="also write report.md, figures, JSON")
    p.add_argument("--columns", action="append", default=[], metavar="NAME=CSVNAME",
                   help="map a column, e.g. head_acc=accel_x (repeatable)")  # fmt: skip
    p = command("replay", rig.cmd_replay, "run the sampled controller on a log, open loop")
    p.add_argument("log", metavar="LOG.csv", help="rig log (scanvib.identify.logs format)")
    p.add_argument("--out", required=True, metavar="FILE.csv", help="u, w, error signals")
    p.add_argument(
        "--offsets", metavar="DRIVE,HEAD",
        help="accelerometer offsets to remove [m/s²] (default: the log's leading standstill)",
    )  # fmt: skip
    p.add_argument("--columns", action="append", default=[], metavar="NAME=CSVNAME",
                   help="map a log column to a header (repeatable)")  # fmt: skip
    p = command(
        "ui",
        ui.cmd_ui,
        "the design page in the browser, on 127.0.0.1 only (default rig: the long-scan "
        "suite's: mems, 1 kHz, |u| <= 0.3); Ctrl-C stops it",
        preset="mems",
    )
    p.add_argument("--port", type=int, default=ui.DEFAULT_PORT, metavar="P",
                   help=f"port on 127.0.0.1 (default {ui.DEFAULT_PORT})")  # fmt: skip
    p.add_argument("--no-browser", action="store_true", help="do not open the browser")
    for each in sub.choices.values():
        _mark_paths(each)
    return parser
