"""scanvib's kernel cache: a folder per source hash, and numba left alone for everyone else."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from scanvib import kernel_cache

#: A fresh interpreter: another numba user's cached function, and one of scanvib's kernels.
SCRIPT = textwrap.dedent(
    """
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import scanvib  # registers scanvib's cache locator
    from numba.core import config
    import other_user  # a numba user outside scanvib, in sys.argv[1]
    from scanvib.model.plant import deadzone
    from scanvib.kernel_cache import SourceKeyedLocator

    assert other_user.plus_one(1.0) == 2.0 and deadzone(2.0, 0.5) == 1.5
    print(json.dumps({
        "numba_cache_dir": config.CACHE_DIR,
        "other": other_user.plus_one._cache._cache_path,
        "ours": deadzone._cache._cache_path,
        "folder": str(SourceKeyedLocator.folder),
    }))
    """
)
OTHER = "from numba import njit\n\n\n@njit(cache=True)\ndef plus_one(x):\n    return x + 1.0\n"


def _probe(tmp_path: Path, numba_cache_dir: Path | None) -> dict[str, str]:
    code = tmp_path / "code"
    code.mkdir(exist_ok=True)
    (code / "other_user.py").write_text(OTHER)
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    if numba_cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(numba_cache_dir)
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(code)], env=env, check=True, capture_output=True,
        text=True,
    )  # fmt: skip
    return json.loads(done.stdout.splitlines()[-1])


def _index_files(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*.nbi"))


def test_other_numba_users_keep_the_default_location(tmp_path: Path) -> None:
    found = _probe(tmp_path, None)
    code, xdg = tmp_path / "code", tmp_path / "xdg"
    assert found["numba_cache_dir"] == ""  # numba's global setting untouched
    # numba's default for a module with a writable folder: its __pycache__.
    assert Path(found["other"]) == code / "__pycache__"
    assert any(n.startswith("other_user.plus_one") for n in _index_files(code / "__pycache__"))
    # scanvib's kernel: in the source-keyed folder, by room.
    folder = Path(found["folder"])
    assert folder.parent == xdg / "scanvib" and folder.name.endswith(kernel_cache.source_digest())
    assert Path(found["ours"]) == folder / "model"
    assert any(n.startswith("plant.deadzone") for n in _index_files(folder / "model"))
    assert not any(n.startswith("other_user") for n in _index_files(xdg))


def test_an_explicit_numba_cache_dir_is_respected(tmp_path: Path) -> None:
    explicit = tmp_path / "explicit"
    found = _probe(tmp_path, explicit)
    assert Path(found["numba_cache_dir"]) == explicit  # numba's own reading of the variable
    assert Path(found["other"]).parent == explicit  # numba's placement under it
    assert Path(found["ours"]).is_relative_to(explicit / "scanvib")
    assert not (tmp_path / "xdg").exists()


def test_the_key_covers_every_module_and_its_path(tmp_path: Path) -> None:
    root = tmp_path / "pkg"
    (root / "sim").mkdir(parents=True)
    (root / "sim" / "a.py").write_text("x = 1\n")
    (root / "b.py").write_text("y = 2\n")
    first = kernel_cache.source_digest(root)
    assert kernel_cache.source_digest(root) == first  # deterministic
    (root / "b.py").write_text("y = 3\n")  # an edit anywhere
    edited = kernel_cache.source_digest(root)
    assert edited != first
    (root / "sim" / "a.py").rename(root / "a.py")  # same bytes, another room
    assert kernel_cache.source_digest(root) != edited
