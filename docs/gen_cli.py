"""MkDocs hook: the CLI reference page, generated from the argparse parser at build time.

``mkdocs.yml`` registers this file under ``hooks:``. On every build,
:func:`on_files` renders :func:`cli_markdown` from
``scanvib.cli.parser.build_parser()`` and adds it to the site as ``cli.md``,
a page that exists only in the build (never in ``docs/``), so the reference
cannot drift from the parser. ``tests/test_docs.py`` imports this file to
check that every command and option of the parser is on the page.

argparse has no public API to list a parser's commands and options, so this
reads its documented-by-use attributes (``_actions``, ``_action_groups``,
``choices`` of the subparsers action), as argparse's own help formatter does.
Only the standard library and scanvib are imported at module level; MkDocs is
imported inside the hook, so the page can be rendered (and tested) without it.

Examples
--------
>>> text = cli_markdown()
>>> "## scanvib simulate" in text and "`--out FILE.csv`" in text
True
"""

from __future__ import annotations

import argparse
from collections.abc import Iterable
from typing import Any

__all__ = ["CLI_PAGE", "USAGE_WIDTH", "cli_markdown", "commands", "on_files"]

#: Where the generated page sits in the site (``nav`` in ``mkdocs.yml`` names it).
CLI_PAGE = "cli.md"
#: Line width of the usage blocks (fixed, so the page does not depend on the terminal).
USAGE_WIDTH = 88
#: Title of the argument group of parameter flags that every command shares.
SHARED_GROUP_PREFIX = "parameters"

_ESCAPES = str.maketrans({c: "\\" + c for c in "\\`*_[]|"} | {"<": "&lt;"})


def _text(s: str) -> str:
    """``s`` as literal Markdown text (no emphasis, links, HTML or table cell breaks)."""
    return " ".join(s.split()).translate(_ESCAPES)


def _code(s: str) -> str:
    """``s`` as a Markdown code span (a ``|`` inside one does not split a table cell)."""
    return "`" + s.replace("`", "'") + "`"


def _fixed_width(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` with a help formatter of :data:`USAGE_WIDTH` columns."""
    parser.formatter_class = lambda prog: argparse.HelpFormatter(prog, width=USAGE_WIDTH)
    return parser


def commands(parser: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """The subcommands of ``parser``: name → (one-line help, subparser), in parser order.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        A parser with one ``add_subparsers()`` action.

    Returns
    -------
    dict
        Command name → (its ``help=`` text, its parser).

    Examples
    --------
    >>> from scanvib.cli.parser import build_parser
    >>> "simulate" in commands(build_parser())
    True
    """
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help or "" for a in action._choices_actions}
            return {name: (helps.get(name, ""), p) for name, p in action.choices.items()}
    return {}


def _metavar(action: argparse.Action) -> str:
    if action.metavar is not None:
        return str(action.metavar)
    if action.choices is not None:
        return "{" + ",".join(map(str, action.choices)) + "}"
    return action.dest.upper() if action.option_strings else action.dest


def _invocation(action: argparse.Action) -> str:
    """How an option is written: ``--out DIR``, ``--feedforward, --no-feedforward``, ``LOG``."""
    mv = _metavar(action)
    arg = {"+": f"{mv} [{mv} ...]", "*": f"[{mv} ...]", "?": f"[{mv}]"}.get(str(action.nargs), mv)
    if not action.option_strings:
        return arg
    if action.nargs == 0:
        return ", ".join(action.option_strings)
    return ", ".join(f"{o} {arg}" for o in action.option_strings)


def _help(action: argparse.Action, prog: str) -> str:
    """The help text with argparse's ``%(...)s`` fields filled in, as argparse prints it."""
    text = action.help or ""
    if "%" in text:
        fields = {k: v for k, v in vars(action).items() if v is not argparse.SUPPRESS}
        fields["prog"] = prog
        text = text % fields
    return text


def _default(action: argparse.Action) -> str:
    """The default worth showing ('' when there is none, or it is implied by the option)."""
    if action.required:
        return "required"
    d = action.default
    implied = (argparse._StoreConstAction, argparse._HelpAction, argparse._VersionAction)
    if isinstance(action, implied) or d is None or d is argparse.SUPPRESS or d == []:
        return ""
    return _code(str(d))


def _table(actions: Iterable[argparse.Action], prog: str, *, with_help: bool = True) -> list[str]:
    """A Markdown table of ``actions`` (empty if none is shown)."""
    rows = [
        f"| {_code(_invocation(a))} | {_text(_help(a, prog))} | {_default(a)} |"
        for a in actions
        if a.help is not argparse.SUPPRESS
        and (with_help or not isinstance(a, argparse._HelpAction))
    ]
    return ["| option | meaning | default |", "|---|---|---|", *rows] if rows else []


def _signature(group: argparse._ArgumentGroup) -> tuple[Any, ...]:
    """What a reader sees of an argument group, defaults aside (to spot the shared one)."""
    return tuple(
        (tuple(a.option_strings), a.metavar, a.help, a.nargs) for a in group._group_actions
    )


def _groups(parser: argparse.ArgumentParser) -> list[argparse._ArgumentGroup]:
    return [g for g in parser._action_groups if g._group_actions]


def _shared_group(parsers: list[argparse.ArgumentParser]) -> argparse._ArgumentGroup | None:
    """The parameter-flag group, if every command has the same one."""
    found = [
        [g for g in _groups(p) if (g.title or "").startswith(SHARED_GROUP_PREFIX)] for p in parsers
    ]
    if not parsers or any(len(f) != 1 for f in found):
        return None
    first = found[0][0]
    return first if all(_signature(f[0]) == _signature(first) for f in found) else None


def _default_notes(
    group: argparse._ArgumentGroup, parser: argparse.ArgumentParser, shared: argparse._ArgumentGroup
) -> list[str]:
    """The shared flags whose default differs in this command."""
    base = {a.dest: a.default for a in shared._group_actions}
    notes = []
    for a in group._group_actions:
        value = parser.get_default(a.dest)
        if value != base.get(a.dest):
            notes.append(f"{_code(a.option_strings[0])} defaults to {_code(str(value))}")
    return notes


def _exit_statuses() -> list[str]:
    """The exit-status table, read off the error classes and the CLI's constants."""
    from scanvib.cli import EXIT_INTERNAL, EXIT_PIPE
    from scanvib.errors import ScanvibError, SimulationError

    return [
        "| exit status | meaning |",
        "|---|---|",
        "| 0 | success |",
        f"| {ScanvibError.exit_status} | refused input: one line `scanvib: error: ...` on stderr "
        "that names the field, the value and what is allowed; nothing is written |",
        f"| {SimulationError.exit_status} | a run that failed: it diverged (the message gives the "
        "time) or its loop is unstable (found before the run starts) |",
        f"| {EXIT_INTERNAL} | internal error (a bug): one line, `SCANVIB_DEBUG=1` shows "
        "the traceback |",
        "| 130 | interrupted; finished outputs are kept |",
        f"| {EXIT_PIPE} | the reader of stdout went away (`scanvib config | head`) |",
    ]


def cli_markdown(parser: argparse.ArgumentParser | None = None) -> str:
    """The CLI reference page (Markdown) of the ``scanvib`` command.

    Every command with its description, its usage as argparse prints it, and
    every option with its help text and default. The parameter flags every
    command shares are listed once; a command whose defaults for them differ
    says so.

    Parameters
    ----------
    parser : argparse.ArgumentParser, optional
        The parser to document (default: ``scanvib.cli.parser.build_parser()``).

    Returns
    -------
    str
        The page, ending in a newline.

    Examples
    --------
    >>> page = cli_markdown()
    >>> page.startswith("# CLI reference")
    True
    >>> "{#export-c}" in page
    True
    """
    if parser is None:
        from scanvib.cli.parser import build_parser

        parser = build_parser()
    prog = parser.prog
    cmds = commands(parser)
    for _, p in cmds.values():
        _fixed_width(p)
    _fixed_width(parser)
    shared = _shared_group([p for _, p in cmds.values()])

    out = [
        "# CLI reference",
        "",
        "This page is generated from the command's argument parser",
        "(`scanvib.cli.parser.build_parser()`) each time the site is built, so it",
        f"always matches `{prog} COMMAND --help`; every command also takes `-h`, `--help`.",
        "",
        *_exit_statuses(),
        "",
        "```text",
        parser.format_usage().rstrip(),
        "```",
        "",
        *_table(
            (a for a in parser._actions if not isinstance(a, argparse._SubParsersAction)), prog
        ),
        "",
        "## Commands",
        "",
        "| command | what it does |",
        "|---|---|",
        *(f"| [{_code(name)}](#{name}) | {_text(doc)} |" for name, (doc, _) in cmds.items()),
        "",
    ]
    if shared is not None:
        out += [
            "## Parameter flags {#parameter-flags}",
            "",
            "Every command takes the same parameter flags; they build the configuration",
            "the command works on. In `--help` they are the group",
            f"*{_text(shared.title or '')}*: sources apply in that order, later ones winning.",
            "",
            *_table(shared._group_actions, prog),
            "",
        ]
    for name, (doc, p) in cmds.items():
        text = _text(p.description or doc).rstrip(".")
        out += [f"## {prog} {name} {{#{name}}}", "", text[:1].upper() + text[1:] + ".", ""]
        out += ["```text", p.format_usage().rstrip(), "```", ""]
        for group in _groups(p):
            if shared is not None and _signature(group) == _signature(shared):
                notes = _default_notes(group, p, shared)
                more = f" Here {', '.join(notes)}." if notes else ""
                out += [f"Takes the [parameter flags](#parameter-flags).{more}", ""]
                continue
            rows = _table(group._group_actions, p.prog, with_help=False)
            if rows:
                title = (group.title or "options").capitalize()
                out += [f"**{_text(title)}**", "", *rows, ""]
    return "\n".join(out).rstrip() + "\n"


def on_files(files: Any, config: Any) -> Any:
    """MkDocs ``on_files`` event: add the generated CLI reference as :data:`CLI_PAGE`."""
    from mkdocs.exceptions import PluginError
    from mkdocs.structure.files import File

    if files.get_file_from_path(CLI_PAGE) is not None:
        raise PluginError(f"docs/{CLI_PAGE} is generated by docs/gen_cli.py; remove the file")
    files.append(File.generated(config, CLI_PAGE, content=cli_markdown()))
    return files
