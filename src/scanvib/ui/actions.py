"""The design page's buttons: the C export as a zip, and the suite's comparison table.

"save design" is :func:`scanvib.ui.state.design_toml`. :func:`export_zip` writes
the folder of ``scanvib export-c`` (:func:`scanvib.export.c.export_c`) into a
temporary folder and returns it zipped; :func:`compare_table` runs
``scanvib compare``'s study (:func:`scanvib.studies.compare.run_compare`) on the
current design and returns its table (:func:`scanvib.studies.compare_report.table_markdown`).
"""

from __future__ import annotations

import io
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

from scanvib.config.params import Config
from scanvib.config.sources import apply
from scanvib.errors import ParameterError
from scanvib.export.c import export_c
from scanvib.studies.compare import run_compare
from scanvib.studies.compare_report import recommended, table_markdown
from scanvib.ui.state import OWN_KINDS, Composed

__all__ = ["EXPORT_FOLDER", "compare_base", "compare_table", "export_zip"]

#: The folder inside the zip.
EXPORT_FOLDER = "scanvib_ctrl"


def export_zip(done: Composed, warn: Callable[[str], None] | None = None) -> bytes:
    """The ``export-c`` folder of the current design, zipped (``EXPORT_FOLDER/...``).

    Raises
    ------
    ScanvibError
        As ``scanvib export-c`` (e.g. a continuous or passive design), or for a
        ``compare`` method, which is no configuration of its own.
    """
    if not done.own:
        raise ParameterError(
            f"controller.kind = {done.choice.kind!r} is a method of scanvib compare; allowed "
            f"for export C: {', '.join(OWN_KINDS)}"
        )
    buffer = io.BytesIO()
    with tempfile.TemporaryDirectory(prefix="scanvib-ui-") as tmp:
        folder = Path(tmp) / EXPORT_FOLDER
        written, _ = export_c(done.config, folder, warn=warn)
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for path in sorted(written):
                archive.write(path, f"{EXPORT_FOLDER}/{path.name}")
    return buffer.getvalue()


def compare_base(done: Composed) -> Config:
    """The base configuration ``scanvib compare`` runs for the current design.

    The chosen gains (Eq. 17 methods) or the rig design (``controller.kind = 'rig'``,
    with its weights), sensors, sample rate and duration; every scenario of the suite.

    Examples
    --------
    >>> from scanvib.ui.state import Choice, compose, rig_from_preset
    >>> rig = rig_from_preset("mems")
    >>> base = compare_base(compose(rig, Choice.of(rig.config)._replace(beta=90.0)))
    >>> base.controller.kind, base.controller.beta
    ('paper', 90.0)
    """
    if done.choice.kind != "rig":
        return apply(done.base, {"controller": {"kind": "paper"}})
    c = done.config.controller
    return apply(done.base, {"controller": {"kind": "rig", "offset_tracking": c.offset_tracking},
                             "design": done.config.design.to_dict()})  # fmt: skip


def compare_table(
    done: Composed,
    progress: Callable[[str], None] | None = None,
    only: list[str] | None = None,
    methods: list[str] | None = None,
) -> str:
    """The comparison of every method on every scenario for the current design, as Markdown.

    ``progress`` receives each scenario's name as its runs begin; ``only`` and
    ``methods``: these scenarios and methods (default: all, as the page's button runs it).
    """
    quiet = progress or (lambda _text: None)
    cmp = run_compare(compare_base(done), only=only, methods=methods, progress=quiet)
    lines = table_markdown(cmp)
    for s in cmp.scenarios:
        pick = recommended(cmp.outcomes[s.name])
        lines.append("")
        lines.append(f"{s.name}: recommended **{pick or 'none'}**")
    return "\n".join(lines)
