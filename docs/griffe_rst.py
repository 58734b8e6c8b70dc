"""Griffe extension: the reStructuredText in scanvib's docstrings, as Markdown for the site.

scanvib's docstrings follow numpydoc, whose prose is reStructuredText: Sphinx
roles (``:func:`simulate```, ``:class:`~scanvib.config.params.Config```),
simple tables (columns under ``=====`` borders) and literal blocks introduced
by ``::``. Markdown would print all three literally. This extension
(``extensions:`` of the mkdocstrings Python handler in ``mkdocs.yml``)
rewrites every docstring of the package once it is loaded:

- a role becomes an *optional* cross-reference of mkdocs-autorefs: a link
  when the target is documented on the site, plain code when it is not (a
  private helper, NumPy), so a reference never breaks the strict build.
  Relative names are resolved in the scope of the docstring's object, as
  Sphinx does; ``~`` shows the last component only;
- a simple table becomes a Markdown table (continuation lines joined;
  columns found by the visual position of the borders, so combining accents
  as in x̃̇_s do not shift them);
- ``text::`` becomes ``text:`` and a lone ``::`` line goes (the indented block
  after it is already a Markdown code block);
- a module constant documented Sphinx-style, with ``#:`` comment lines just
  above its assignment, gets that text as its docstring.

Only the standard library and griffe are imported; the package is not
changed, only griffe's copy of its docstrings.

Examples
--------
>>> print(table_to_markdown(["=== ====", "a   b", "=== ===="]))
|  |  |
|---|---|
| a | b |
>>> rewrite_roles(":func:`~scanvib.sim.simulate.simulate`", None)
'<autoref identifier="scanvib.sim.simulate.simulate" optional><code>simulate</code></autoref>'
"""

from __future__ import annotations

import html
import re
import unicodedata
from pathlib import Path
from typing import Any

import griffe

__all__ = [
    "ROLE",
    "RstToMarkdown",
    "comment_docstring",
    "markdown",
    "resolve",
    "rewrite_roles",
    "table_to_markdown",
]

#: A Sphinx role: ``:func:`target```, ``:py:class:`~target```, ``:mod:`title <target>```.
ROLE = re.compile(
    r":(?:py:)?(?:func|class|meth|mod|data|attr|exc|obj|const|type):"
    r"`(?P<tilde>~?)(?P<body>[^`]+?)`"
)
#: The border line of a simple table: runs of ``=`` separated by spaces.
BORDER = re.compile(r"^(?P<indent>[ ]*)=+(?: +=+)+[ ]*$")
#: The end of a paragraph that introduces a literal block.
LITERAL = re.compile(r"(?<=\S)::[ \t]*$", re.M)


def resolve(name: str, obj: griffe.Object | None) -> str:
    """The full dotted path of ``name`` as seen from ``obj`` (``name`` if it does not resolve).

    Parameters
    ----------
    name : str
        A dotted name as written in a docstring, e.g. ``Config.with_values``.
    obj : griffe.Object or None
        The object whose docstring holds it (None: no scope).

    Returns
    -------
    str
        E.g. ``scanvib.config.params.Config.with_values``.
    """
    name = name.lstrip(".")
    if obj is None or name.startswith("scanvib."):
        return name
    head, _, rest = name.partition(".")
    try:
        full = obj.resolve(head)
    except Exception:  # griffe's NameResolutionError and kin: keep the name as written
        return name
    return f"{full}.{rest}" if rest else full


def rewrite_roles(text: str, obj: griffe.Object | None) -> str:
    """``text`` with every Sphinx role replaced by an optional autorefs cross-reference."""

    def one(match: re.Match[str]) -> str:
        body = match["body"].strip()
        titled = re.fullmatch(r"(?P<title>.+?)\s*<(?P<target>[^>]+)>", body)
        target = titled["target"] if titled else body
        title = titled["title"] if titled else target.lstrip(".")
        if match["tilde"] and not titled:
            title = title.rsplit(".", 1)[-1]
        ident = html.escape(resolve(target, obj), quote=True)
        return f'<autoref identifier="{ident}" optional><code>{html.escape(title)}</code></autoref>'

    return ROLE.sub(one, text)


def _columns(line: str) -> list[str]:
    """``line`` as visual columns: each base character with its combining marks."""
    cols: list[str] = []
    for ch in line:
        if cols and unicodedata.combining(ch):
            cols[-1] += ch
        else:
            cols.append(ch)
    return cols


def _cells(line: str, starts: list[int]) -> list[str]:
    cols = _columns(line)
    bounds = [*starts[1:], max(len(cols), starts[-1])]
    return ["".join(cols[a:b]).strip() for a, b in zip(starts, bounds, strict=True)]


def _escape_pipes(text: str) -> str:
    """``|`` outside code spans escaped, so it does not split a Markdown table cell."""
    parts = text.split("`")
    return "`".join(p.replace("|", "\\|") if i % 2 == 0 else p for i, p in enumerate(parts))


def table_to_markdown(lines: list[str]) -> str:
    """A reStructuredText simple table (its lines, borders included) as a Markdown table.

    Parameters
    ----------
    lines : list of str
        From the first border to the last; two borders (no header) or three.

    Returns
    -------
    str
        The Markdown table (an empty header row when the table has none).
    """
    borders = [i for i, line in enumerate(lines) if BORDER.match(line)]
    starts = [m.start() for m in re.finditer(r"=+", lines[0])]
    rows: list[list[str]] = []
    header: list[str] | None = None
    for i, line in enumerate(lines):
        if i in borders:
            if len(borders) == 3 and i == borders[1]:
                header, rows = (rows[0] if rows else None), []
            continue
        if not line.strip():
            continue
        cells = _cells(line, starts)
        if rows and not cells[0]:  # a continuation line
            rows[-1] = [f"{a} {b}".strip() for a, b in zip(rows[-1], cells, strict=True)]
        else:
            rows.append(cells)
    head = header or [""] * len(starts)
    out = ["| " + " | ".join(_escape_pipes(c) for c in head) + " |"]
    out.append("|" + "---|" * len(starts))
    out += ["| " + " | ".join(_escape_pipes(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def _tables(text: str) -> str:
    lines = text.split("\n")
    out: list[str] = []
    i = 0
    while i < len(lines):
        m = BORDER.match(lines[i])
        if not m:
            out.append(lines[i])
            i += 1
            continue
        borders = [i]
        j = i + 1
        while j < len(lines) and len(borders) < 3:
            if BORDER.match(lines[j]):
                borders.append(j)
                # A third border follows a header; after the body comes a blank line or the end.
                if j + 1 >= len(lines) or not lines[j + 1].strip() or len(borders) == 3:
                    break
            j += 1
        if len(borders) < 2:
            out.append(lines[i])
            i += 1
            continue
        end = borders[-1]
        indent = m["indent"]
        block = [line[len(indent) :] for line in lines[i : end + 1]]
        out += [indent + row for row in table_to_markdown(block).split("\n")]
        i = end + 1
    return "\n".join(out)


def markdown(text: str, obj: griffe.Object | None = None) -> str:
    """A docstring's reStructuredText (tables, literal markers, roles) as Markdown.

    Parameters
    ----------
    text : str
        The docstring.
    obj : griffe.Object, optional
        Its object, the scope of relative names in roles.

    Returns
    -------
    str
        The docstring for mkdocstrings.
    """
    text = _tables(text)
    text = re.sub(r"^[ \t]*::[ \t]*$", "", text, flags=re.M)
    text = LITERAL.sub(":", text)
    return rewrite_roles(text, obj)


def comment_docstring(obj: griffe.Object, lines: list[str]) -> str | None:
    """The ``#:`` comment lines just above an attribute's assignment, as one text (or None).

    Parameters
    ----------
    obj : griffe.Object
        An attribute (``obj.lineno`` is its first line, 1-based).
    lines : list of str
        The source lines of its module.

    Returns
    -------
    str or None
        The comment text without the ``#:`` markers.
    """
    if obj.lineno is None:
        return None
    found: list[str] = []
    i = obj.lineno - 2
    while i >= 0 and lines[i].lstrip().startswith("#:"):
        found.insert(0, lines[i].lstrip()[2:].removeprefix(" "))
        i -= 1
    return "\n".join(found) if found else None


def _add_comment_docstrings(module: griffe.Object, parser: Any) -> None:
    path = module.filepath
    if not isinstance(path, Path):  # a namespace package has a list of folders
        return
    lines = path.read_text(encoding="utf-8").split("\n")
    for member in module.members.values():
        if member.is_alias or not member.is_attribute or member.docstring is not None:
            continue
        text = comment_docstring(member, lines)  # type: ignore[arg-type]
        if text:
            member.docstring = griffe.Docstring(
                text,
                lineno=member.lineno,
                parent=member,
                parser=parser,  # type: ignore[arg-type]
            )


def _walk(obj: griffe.Object, seen: set[str], parser: Any = None) -> None:
    if obj.path in seen:
        return
    seen.add(obj.path)
    if obj.is_module:
        _add_comment_docstrings(obj, parser)
    if obj.docstring is not None:
        obj.docstring.value = markdown(obj.docstring.value, obj)
    for member in obj.members.values():
        if not member.is_alias:
            _walk(member, seen, parser)  # type: ignore[arg-type]


class RstToMarkdown(griffe.Extension):
    """Rewrite every docstring of a package once it is loaded (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        parser = pkg.docstring.parser if pkg.docstring is not None else None
        _walk(pkg, set(), parser)
