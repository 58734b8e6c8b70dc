"""The documentation site cannot drift from the code.

The CLI reference is generated from the argparse parser by ``docs/gen_cli.py``
(an MkDocs hook); these tests check that every command and every option of
the parser is on that page with its usage and help text, that the hook puts
the page into the build, that every module of every room has its place in the
API reference, and that the pages cite nothing outside the repository.
"""

from __future__ import annotations

import argparse
import doctest
import importlib.util
import re
from pathlib import Path
from types import ModuleType

import pytest

from scanvib.cli.parser import build_parser

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PACKAGE = ROOT / "src" / "scanvib"
ROOMS = ("config", "model", "io", "rig", "discrete", "sim", "analysis", "tuning", "identify",
         "export", "studies", "ui")  # fmt: skip


def load(path: Path) -> ModuleType:
    """A hook file of ``docs/`` as a module (it is not part of the package)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def gen_cli() -> ModuleType:
    return load(DOCS / "gen_cli.py")


@pytest.fixture(scope="module")
def page(gen_cli: ModuleType) -> str:
    return gen_cli.cli_markdown()


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """The parser's subcommands, read with argparse itself (not with the generator)."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def section(page: str, name: str) -> str:
    """The part of the page about one command."""
    start = page.index(f"## scanvib {name} {{#{name}}}")
    end = page.find("\n## ", start + 1)
    return page[start : end if end > 0 else len(page)]


def test_every_subcommand_has_a_section_and_a_row(page: str) -> None:
    commands = subcommands()
    assert len(commands) >= 13
    for name in commands:
        assert f"## scanvib {name} {{#{name}}}" in page, name
        assert f"| [`{name}`](#{name}) |" in page, name


def words(text: str) -> str:
    """The words of a text, without Markdown escapes and entities."""
    plain = re.sub(r"\\(.)", r"\1", text).replace("&lt;", "<")
    return " ".join(re.findall(r"\w+", plain))


def test_every_option_is_documented_with_its_help(page: str) -> None:
    for name, parser in subcommands().items():
        own = section(page, name)
        for group in parser._action_groups:
            # The parameter flags every command shares are listed once, at the top.
            shared = (group.title or "").startswith("parameters")
            text = page if shared else own
            for action in group._group_actions:
                if isinstance(action, argparse._HelpAction):
                    continue
                for option in action.option_strings or [action.metavar or action.dest]:
                    row = r"^\| `[^`]*(?<![\w-])" + re.escape(option) + r"(?![\w-])"
                    assert re.search(row, text, re.M), f"{name}: {option}"
                assert words(action.help or "") in words(text), f"{name}: {action.help}"


def test_usage_is_argparse_usage(page: str, gen_cli: ModuleType) -> None:
    for name, parser in subcommands().items():
        parser.formatter_class = lambda prog: argparse.HelpFormatter(
            prog, width=gen_cli.USAGE_WIDTH
        )
        assert parser.format_usage().rstrip() in section(page, name), name


def test_changed_defaults_are_said(page: str) -> None:
    """Commands that default to another preset say so (their --help line does not)."""
    for name, parser in subcommands().items():
        if parser.get_default("preset") != "paper":
            assert f"`--preset` defaults to `{parser.get_default('preset')}`" in section(page, name)


def test_the_hook_adds_the_page_to_the_build(gen_cli: ModuleType) -> None:
    pytest.importorskip("mkdocs")
    from mkdocs.config import load_config
    from mkdocs.structure.files import Files

    config = load_config(str(ROOT / "mkdocs.yml"))
    files = config.plugins.on_files(Files([]), config=config)
    generated = files.get_file_from_path(gen_cli.CLI_PAGE)
    assert generated is not None
    assert generated.content_string == gen_cli.cli_markdown()
    assert not (DOCS / gen_cli.CLI_PAGE).exists(), "the CLI page is generated, never committed"


@pytest.fixture(scope="module")
def gen_reference() -> ModuleType:
    return load(DOCS / "gen_reference.py")


@pytest.mark.parametrize("room", ROOMS)
def test_every_module_of_a_room_is_documented(room: str, gen_reference: ModuleType) -> None:
    text = gen_reference.fill((DOCS / "reference" / f"{room}.md").read_text(encoding="utf-8"), room)
    modules = sorted(p.stem for p in (PACKAGE / room).glob("*.py") if p.stem != "__init__")
    assert modules
    for module in modules:
        assert f"::: scanvib.{room}.{module}\n" in text, f"scanvib.{room}.{module}"
    # Each module once, and no module that is not there.
    blocks = re.findall(r"^::: (\S+)$", text, re.M)
    assert len(blocks) == len(set(blocks))
    for name in blocks:
        path = ROOT / "src" / Path(*name.split("."))
        assert path.with_suffix(".py").is_file() or (path / "__init__.py").is_file(), name


def test_hook_examples(gen_cli: ModuleType, gen_reference: ModuleType) -> None:
    for module in (gen_cli, gen_reference):
        failed, tried = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert tried > 0 and failed == 0, module.__name__


def test_every_page_is_in_the_nav() -> None:
    nav = (ROOT / "mkdocs.yml").read_text(encoding="utf-8")
    pages = [p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")]
    for page in [*pages, "cli.md"]:
        assert f": {page}" in nav or f"- {page}" in nav, page
    for room in ROOMS:
        assert f"reference/{room}.md" in nav


def test_docs_cite_nothing_outside_the_repository() -> None:
    for path in [*DOCS.rglob("*.md"), ROOT / "mkdocs.yml"]:
        text = path.read_text(encoding="utf-8")
        assert "shared/" not in text, path
        for target in re.findall(r"\]\(([^)#]+)", text):
            if not target.startswith(("http://", "https://")):
                assert (path.parent / target).resolve().is_relative_to(ROOT), (path, target)


def resolves(name: str) -> bool:
    """Whether a dotted name is a module or an attribute of one."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: object = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for part in parts[i:]:
            if not hasattr(obj, part):
                return False
            obj = getattr(obj, part)
        return True
    return False


def test_names_and_paths_the_pages_cite_exist() -> None:
    """A module moved or renamed shows up here, not as a stale page."""
    for path in DOCS.rglob("*.md"):
        text = path.read_text(encoding="utf-8")
        for name in set(re.findall(r"\bscanvib(?:\.[A-Za-z_]\w*)+", text)) - {"scanvib.md"}:
            assert resolves(name), f"{path.name}: {name}"
        cited = r"\b((?:src/)?(?:scanvib|tests|bench|examples)/[\w./-]+\.(?:py|md|csv))"
        for rel in set(re.findall(cited, text)):
            where = ROOT / "src" / rel if rel.startswith("scanvib/") else ROOT / rel
            assert where.exists(), f"{path.name}: {rel}"


def test_every_example_is_on_the_examples_page() -> None:
    page = (DOCS / "examples.md").read_text(encoding="utf-8")
    scripts = sorted((ROOT / "examples").glob("*.py"))
    assert len(scripts) >= 5
    for script in scripts:
        assert f"--8<--\nexamples/{script.name}\n--8<--" in page, script.name
