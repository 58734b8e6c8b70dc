"""The flag layer every command shares: parameter flags, configuration, inputs and outputs.

Each command goes through the same steps before any work starts: the
configuration is assembled and every setting the user made must take effect
(:func:`config_from_args`); the inputs and all outputs are resolved together
(:func:`outputs_for`, :class:`scanvib.io.files.Outputs`), so no output can
overwrite an input or another output.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Collection, Iterable, Mapping
from typing import Any, NoReturn

from scanvib.config.effect import check_settings
from scanvib.config.params import Config
from scanvib.config.sources import Assembled, assemble
from scanvib.gateway.text import printable
from scanvib.io.files import Outputs, json_safe

__all__ = [
    "DEFAULT_SAID",
    "FLAG_KEYS",
    "HelpFormatter",
    "Parser",
    "add_parameter_flags",
    "assembled_from_args",
    "config_from_args",
    "json_line",
    "outputs_for",
    "say",
    "warn",
]

#: Named flag → (section, key).
FLAG_KEYS: dict[str, tuple[str, str]] = {
    "controller": ("controller", "kind"),
    "alpha": ("controller", "alpha"),
    "beta": ("controller", "beta"),
    "T": ("controller", "T"),
    "feedforward": ("controller", "feedforward"),
    "passive_input": ("controller", "passive_input"),
    "omega": ("reference", "omega"),
    "xi": ("reference", "xi"),
    "speed": ("reference", "speed"),
    "duration": ("simulation", "duration"),
    "dt": ("simulation", "dt"),
    "solver": ("simulation", "solver"),
}


#: Flags whose ``--help`` line names the command's default (it differs between commands).
DEFAULT_SAID = ("preset",)


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter, adding "(default: …)" to the flags of :data:`DEFAULT_SAID`.

    The default is the command's own (``scanvib experiment --help`` says mems,
    ``scanvib simulate --help`` paper) while the help text stays the same for
    every command, so the CLI reference lists the shared flags once.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = super()._get_help_string(action)
        if action.dest in DEFAULT_SAID and text is not None:
            text += " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line with exit status 2.

    Its help names the command's own default ``--preset`` (:class:`HelpFormatter`).
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("scanvib").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"scanvib: error: {where}{message}\n")


def add_parameter_flags(parser: argparse.ArgumentParser, preset: str = "paper") -> None:
    """The parameter flags shared by every command that builds a configuration.

    ``preset`` is the command's default ``--preset`` (a :class:`Parser`'s help names it).
    """
    g = parser.add_argument_group("parameters (preset < --config < flags < --set)")
    g.add_argument("--preset", default=preset, help="named preset")
    g.add_argument("--config", metavar="FILE", help="TOML file with [plant] [controller] ...")
    g.add_argument("--controller", metavar="KIND", help="paper, passive, rig or open-loop")
    g.add_argument("--alpha", metavar="A", help="α, virtual damping gain [1/s]")
    g.add_argument("--beta", metavar="B", help="β, controller gain [1/s]")
    g.add_argument("--T", metavar="T", help="T, estimator time constant [s]")
    g.add_argument(
        "--feedforward",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="speed feed-forward (beyond the paper)",
    )
    g.add_argument("--passive-input", metavar="U", help="passive constant input, or 'matched'")
    g.add_argument("--omega", metavar="W", help="ω, reference natural frequency [rad/s]")
    g.add_argument("--xi", metavar="XI", help="ξ, reference damping ratio")
    g.add_argument("--speed", metavar="V", help="V_d, final scanning speed [m/s]")
    g.add_argument("--duration", metavar="S", help="simulated time [s]")
    g.add_argument("--dt", metavar="S", help="fixed step of the rk4 kernel [s]")
    g.add_argument("--solver", metavar="NAME", help="rk4 or reference")
    g.add_argument(
        "--set",
        dest="overrides",
        metavar="SECTION.KEY=VALUE",
        action="append",
        default=[],
        help="override any key (repeatable)",
    )


def assembled_from_args(
    args: argparse.Namespace, defaults: Mapping[str, Mapping[str, Any]] | None = None
) -> Assembled:
    """The configuration of parsed parameter flags and the keys the user set."""
    flags: dict[str, dict[str, Any]] = {}
    for attr, (section, key) in FLAG_KEYS.items():
        value = getattr(args, attr, None)
        if value is not None:
            flags.setdefault(section, {})[key] = value
    return assemble(args.preset, args.config, flags, args.overrides, defaults)


def config_from_args(
    args: argparse.Namespace,
    defaults: Mapping[str, Mapping[str, Any]] | None = None,
    fixed: Collection[str] = (),
    fixed_why: str = "",
    runs: Callable[[Config], Iterable[Config]] | None = None,
) -> Config:
    """Build the configuration from parsed parameter flags; refuse settings that take no effect.

    ``fixed`` are keys the command sets itself; ``runs(config)`` lists the
    configurations a study runs on it (see :func:`scanvib.config.effect.check_settings`).
    """
    built = assembled_from_args(args, defaults)
    check_settings(built.config, built.explicit, fixed=fixed, fixed_why=fixed_why,
                   runs=runs(built.config) if runs is not None else ())  # fmt: skip
    return built.config


def outputs_for(args: argparse.Namespace, config: Config, *extra: tuple[str, Any]) -> Outputs:
    """The output policy of a command, with its inputs (config file, plate file, ``extra``)."""
    inputs: list[tuple[str, Any]] = [("--config", args.config)]
    if config.surface.profile == "file" and config.surface.file:
        inputs.append(("surface.file", config.surface.file))
    return Outputs([*inputs, *extra])


def warn(text: str) -> None:
    """One ``scanvib: warning:`` line on stderr, control characters escaped."""
    print(f"scanvib: warning: {printable(text)}", file=sys.stderr)


def say(text: str) -> None:
    """One line of a command's report on stdout (``wrote ...``), control characters escaped."""
    print(printable(text))


def json_line(obj: Any) -> str:
    """One line of strict JSON (NaN and inf become null, as in every JSON file)."""
    return json.dumps(json_safe(obj), allow_nan=False)
