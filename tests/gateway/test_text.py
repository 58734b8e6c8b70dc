"""Text that stays text (scanvib.gateway.text): escaped control characters and table cells."""

from __future__ import annotations

import unicodedata

from hypothesis import given, settings
from hypothesis import strategies as st

from scanvib.gateway.text import markdown_cell, printable

#: What a terminal or a Markdown table must never receive raw: every C0/C1 control but the
#: tab, DEL, the line and paragraph separators and the bidirectional embeddings, overrides
#: and isolates (derived from the Unicode database, not from the module's pattern).
BIDI = {"LRE", "RLE", "PDF", "LRO", "RLO", "LRI", "RLI", "FSI", "PDI"}


def dangerous(ch: str) -> bool:
    if ch == "\t":
        return False
    return unicodedata.category(ch) in ("Cc", "Zl", "Zp") or unicodedata.bidirectional(ch) in BIDI


DANGEROUS = [chr(c) for c in range(0x2070) if dangerous(chr(c))]


def test_every_dangerous_character_is_escaped_as_python_writes_it() -> None:
    assert len(DANGEROUS) == 32 - 1 + 1 + 32 + 2 + 5 + 4  # C0 but tab, DEL, C1, Zl/Zp, bidi
    for ch in DANGEROUS:
        assert printable(ch) == repr(ch)[1:-1], hex(ord(ch))  # '\x1b', '\r', '\u202e'


def test_the_issue_reproductions() -> None:
    text = "weld\x1b[2J seams\r| every\x07 40 mm"
    assert printable(text) == "weld\\x1b[2J seams\\r| every\\x07 40 mm"
    assert markdown_cell(text) == "weld\\\\x1b[2J seams\\\\r\\| every\\\\x07 40 mm"
    assert split_row("|" + markdown_cell("ends in \\") + "|" + markdown_cell("b") + "|") == [
        "ends in \\\\",
        "b",
    ]
    assert printable("tab\tkept, é and ü kept") == "tab\tkept, é and ü kept"


@settings(max_examples=300, deadline=None)
@given(text=st.text(st.characters(codec="utf-8"), max_size=60))
def test_property_printable_leaves_no_dangerous_character(text: str) -> None:
    out = printable(text)
    assert not any(dangerous(ch) for ch in out)
    assert printable(out) == out  # escaping twice changes nothing
    kept = "".join(ch for ch in text if not dangerous(ch))
    assert "".join(ch for ch in out if not dangerous(ch)).count("\\") >= kept.count("\\")
    if not any(dangerous(ch) for ch in text):
        assert out == text  # nothing else is touched
    else:
        assert len(out) > len(text)


def split_row(row: str) -> list[str]:
    """The cells of a Markdown table row: split on every ``|`` not escaped by a backslash."""
    cells, cell, escaped = [], "", False
    for ch in row:
        if ch == "|" and not escaped:
            cells.append(cell)
            cell = ""
        else:
            cell += ch
        escaped = ch == "\\" and not escaped
    cells.append(cell)
    return cells[1:-1]


@settings(max_examples=300, deadline=None)
@given(cells=st.lists(st.text(st.sampled_from("a|\\\n\r\x1b |b"), max_size=8), min_size=1,
                      max_size=5))  # fmt: skip
def test_property_a_row_of_escaped_cells_keeps_its_cell_count(cells: list[str]) -> None:
    row = "|" + "|".join(markdown_cell(c) for c in cells) + "|"
    assert "\n" not in row and "\r" not in row
    parsed = split_row(row)
    assert len(parsed) == len(cells)
    assert [unescape(p) for p in parsed] == [printable(c) for c in cells]


def unescape(cell: str) -> str:
    """What a Markdown renderer shows for a cell: each backslash escape resolved once."""
    out, k = "", 0
    while k < len(cell):
        if cell[k] == "\\" and k + 1 < len(cell) and cell[k + 1] in "\\|":
            k += 1
        out += cell[k]
        k += 1
    return out
