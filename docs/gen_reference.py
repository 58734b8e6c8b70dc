"""MkDocs hook: fill the API reference pages from the package as it is at build time.

``mkdocs.yml`` registers this file under ``hooks:``; :func:`on_page_markdown`
replaces two kinds of placeholder line:

- ``<!-- modules -->`` on a room page ``docs/reference/ROOM.md`` (optionally
  ``<!-- modules: first second ... -->`` to put some modules first): a line
  of links and one mkdocstrings block ``::: scanvib.ROOM.MODULE`` per module
  found in ``src/scanvib/ROOM`` (subpackages too), so a module added, split
  or removed is documented without editing the page;
- ``<!-- public-api -->`` on ``docs/reference/scanvib.md``: every name of
  ``scanvib.__all__``, grouped by the room it comes from, each documented
  where ``from scanvib import NAME`` finds it (``::: scanvib.NAME``).

Only the standard library is imported; the package is read on disk (its
``__all__`` and its imports parsed with :mod:`ast`), never imported.

Examples
--------
>>> "scanvib.sim.simulate" in room_modules("sim")
True
>>> fill("intro\\n<!-- modules: batch -->\\n", "sim").count("::: scanvib.sim.")  > 3
True
"""

from __future__ import annotations

import ast
import re
from pathlib import Path
from typing import Any

__all__ = [
    "GROUPS",
    "PACKAGE",
    "fill",
    "has_docstring",
    "on_page_markdown",
    "public_api",
    "public_names",
    "room_modules",
]

#: The package source that the reference documents.
PACKAGE = Path(__file__).resolve().parents[1] / "src" / "scanvib"
#: The placeholder line of a room page.
PLACEHOLDER = re.compile(r"^<!-- modules(?::([^>]*))? -->[ \t]*$", re.M)
#: The placeholder line of the public-API page.
PUBLIC_PLACEHOLDER = re.compile(r"^<!-- public-api -->[ \t]*$", re.M)
#: Section title of the public names that come from each room, in page order.
GROUPS = {
    "config": "Configuration",
    "sim": "Simulation",
    "discrete": "The sampled controller",
    "analysis": "Analysis",
    "suite": "The long-scan suite",
    "tuning": "Design search",
    "identify": "Rig identification",
    "export": "C export",
    "errors": "Errors",
}


def has_docstring(path: Path) -> bool:
    """Whether the module at ``path`` has a docstring (read without importing it)."""
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) is not None


def room_modules(room: str, first: tuple[str, ...] = ()) -> list[str]:
    """Dotted names of the public modules of ``scanvib.ROOM``, subpackages included.

    Parameters
    ----------
    room : str
        A subpackage of ``scanvib``, e.g. ``"sim"``.
    first : tuple of str
        Module names (relative to the room) to list first, in this order;
        names that no longer exist are skipped.

    Returns
    -------
    list of str
        E.g. ``["scanvib.sim.simulate", ...]``; the rest in alphabetical order.
        Private modules (``_x.py``) and ``__init__.py`` are left out; a
        subpackage is listed itself when its ``__init__.py`` has a docstring.
    """
    root = PACKAGE / room
    found: list[str] = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if any(p.startswith("_") and p != "__init__" for p in parts) or "__pycache__" in parts:
            continue
        if parts[-1] == "__init__":
            if path.parent == root or not has_docstring(path):
                continue
            parts = parts[:-1]
        found.append(".".join(parts))
    prefix = f"scanvib.{room}."
    ordered = [prefix + name for name in first if prefix + name in found]
    return ordered + [name for name in found if name not in ordered]


def fill(markdown: str, room: str) -> str:
    """``markdown`` with its placeholder replaced by the room's modules.

    Parameters
    ----------
    markdown : str
        A room page.
    room : str
        The room it documents.

    Returns
    -------
    str
        The page with a line of links and one ``:::`` block per module.
    """

    def blocks(match: re.Match[str]) -> str:
        modules = room_modules(room, tuple((match.group(1) or "").split()))
        links = ", ".join(f"[`{m.removeprefix('scanvib.' + room + '.')}`](#{m})" for m in modules)
        return "\n".join([f"Modules: {links}.", "", *(f"::: {m}\n" for m in modules)])

    return PLACEHOLDER.sub(blocks, markdown, count=1)


def public_names() -> tuple[list[str], dict[str, str]]:
    """``scanvib.__all__`` and, per name, the module its static import names.

    Returns
    -------
    names, sources : list of str, dict
        The public names in ``__all__`` order, and name → defining module
        (from the ``from MODULE import NAME`` statements of
        ``scanvib/__init__.py``, those under ``if TYPE_CHECKING:`` included).

    Examples
    --------
    >>> names, sources = public_names()
    >>> "simulate" in names and sources["simulate"].startswith("scanvib.sim")
    True
    """
    tree = ast.parse((PACKAGE / "__init__.py").read_text(encoding="utf-8"))
    names: list[str] = []
    sources: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
                names = list(ast.literal_eval(node.value))  # type: ignore[arg-type]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                sources[alias.asname or alias.name] = node.module
    return names, sources


def public_api() -> str:
    """The public-API section of ``reference/scanvib.md`` (Markdown with ``:::`` blocks).

    A name that is also a room (``scanvib.identify`` is the function, and the
    room of that name) is documented on its room's page and linked from here.

    Examples
    --------
    >>> "::: scanvib.simulate" in public_api()
    True
    """
    names, sources = public_names()
    groups: dict[str, list[str]] = {}
    for name in names:
        if name.startswith("__"):
            continue
        room = sources.get(name, "scanvib.other").split(".")[1]
        groups.setdefault(room, []).append(name)
    for members in groups.values():  # functions first, then classes and data
        members.sort(key=lambda n: (not n[:1].islower(), n.lower()))
    out: list[str] = []
    for room in [*GROUPS, *sorted(set(groups) - set(GROUPS))]:
        if room not in groups:
            continue
        out += [f"## {GROUPS.get(room, room.capitalize())}", ""]
        if room == "errors":
            listed = ", ".join(f"`{n}`" for n in groups[room])
            out += [f"The error classes ({listed}) are those of `scanvib.errors`.", ""]
            out += ["::: scanvib.errors", "    options:", "      heading_level: 3", ""]
            continue
        for name in groups[room]:
            if (PACKAGE / name / "__init__.py").is_file():
                target = f"{sources[name]}.{name}"
                page = sources[name].split(".")[1]
                out += [
                    f"### `{name}` {{#scanvib.{name}-function}}",
                    "",
                    f"`scanvib.{name}` is [`{target}`][{target}], documented with its room",
                    f"([`scanvib.{page}`]({page}.md)). The room's modules are imported as",
                    f"`from scanvib.{name} import MODULE`.",
                    "",
                ]
            else:
                out += [f"::: scanvib.{name}", "    options:", "      heading_level: 3", ""]
    return "\n".join(out)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    """MkDocs ``on_page_markdown`` event: fill the placeholders of the reference pages."""
    uri = page.file.src_uri
    if PUBLIC_PLACEHOLDER.search(markdown):
        return PUBLIC_PLACEHOLDER.sub(lambda _: public_api(), markdown, count=1)
    if uri.startswith("reference/") and PLACEHOLDER.search(markdown):
        room = Path(uri).stem
        if not (PACKAGE / room / "__init__.py").is_file():
            from mkdocs.exceptions import PluginError

            raise PluginError(f"docs/{uri}: there is no room scanvib.{room}")
        return fill(markdown, room)
    return markdown
