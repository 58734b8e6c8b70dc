"""Text that stays text: user strings escaped for terminals, messages and Markdown tables.

A name, a description or a path can hold control characters (ESC, CR, BEL, a
line break) that would move the cursor, ring the bell, start a new line of a
one-line message or break a table. :func:`printable` escapes them the way
Python's ``repr`` does, so the text is still readable and nothing reaches the
terminal raw; :func:`markdown_cell` also escapes ``|``, which ends a cell.

Examples
--------
>>> printable("beta\\x1b[2J\\r\\nnext")
'beta\\\\x1b[2J\\\\r\\\\nnext'
>>> markdown_cell("a|b")
'a\\\\|b'
"""

from __future__ import annotations

import re

__all__ = ["markdown_cell", "printable"]

# C0 controls but tab, DEL, the C1 controls, and the Unicode line/paragraph separators and
# bidirectional overrides, which reorder what a terminal shows.
_CONTROL = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\u2028\u2029\u202a-\u202e\u2066-\u2069]")
_NAMED = {"\n": "\\n", "\r": "\\r"}


def _escape(match: re.Match[str]) -> str:
    ch = match.group()
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def printable(text: str) -> str:
    """``text`` with every control character escaped (``\\x1b``, ``\\r``, ``\\n``, ...).

    Parameters
    ----------
    text : str
        Any text from a user: a file name, a description, an error message.

    Returns
    -------
    str
        The same text on one line, safe to print to a terminal.

    Examples
    --------
    >>> printable("ok\\ttab")
    'ok\\ttab'
    >>> printable("bell\\x07")
    'bell\\\\x07'
    """
    return _CONTROL.sub(_escape, text)


def markdown_cell(text: str) -> str:
    """``text`` for one cell of a Markdown table: :func:`printable`, ``\\`` and ``|`` escaped.

    A backslash is doubled as well: a cell that ends in one would otherwise
    escape the ``|`` that closes it (``a\\`` then ``|`` reads as ``a|``), and
    the table would lose a column. Rendered, ``\\\\`` shows as one backslash.

    Examples
    --------
    >>> markdown_cell("flat | rough\\n")
    'flat \\\\| rough\\\\\\\\n'
    >>> markdown_cell("C:\\\\") + "|"
    'C:\\\\\\\\|'
    """
    return printable(text).replace("\\", "\\\\").replace("|", "\\|")
