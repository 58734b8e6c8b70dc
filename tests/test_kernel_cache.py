"""scanvib's kernel cache: a folder per source hash, and numba left alone for everyone else."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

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


DAY = 86400.0
NOW = 2_000_000_000.0  # a fixed "now" (2033), s since the epoch


def _folder(root: Path, key: int, age_days: float, file_age_days: float | None = None,
            now: float = NOW) -> Path:  # fmt: skip
    """A cache folder named as cache_folder names them, last changed ``age_days`` ago."""
    path = root / f"numba0.68.1-0.1.0-{key:016x}"
    (path / "sim").mkdir(parents=True)
    index = path / "sim" / "simulate.kernel-10.py311.nbi"
    index.write_bytes(b"x")
    stamp = now - age_days * DAY
    inner = stamp if file_age_days is None else now - file_age_days * DAY
    os.utime(index, (inner, inner))
    for p in (path / "sim", path):
        os.utime(p, (stamp, stamp))
    return path


def test_stale_cache_folders_of_other_keys_are_pruned_but_the_newest_kept(tmp_path: Path) -> None:
    root = tmp_path / "scanvib"
    current = _folder(root, 0, 100.0)  # the folder in use: never removed, whatever its age
    ages = {1: 1.0, 2: 2.0, 3: 8.0, 4: 9.0, 5: 10.0, 6: 30.0}
    folders = {k: _folder(root, k, age) for k, age in ages.items()}
    touched = _folder(root, 7, 50.0, file_age_days=0.5)  # a kernel saved 12 h ago: recent
    # Not ours: other names, a file, and a link to a folder elsewhere (its target is kept).
    (root / "notes").mkdir()
    (root / "numba0.68.1-0.1.0-xyz").mkdir()
    (root / "numba0.68.1-0.1.0-00000000000000aa.txt").write_text("keep")
    elsewhere = _folder(tmp_path / "elsewhere", 9, 365.0)
    (root / "numba0.68.1-0.1.0-00000000000000bb").symlink_to(elsewhere)
    for p in (root / "notes", root / "numba0.68.1-0.1.0-xyz"):
        os.utime(p, (NOW - 365 * DAY, NOW - 365 * DAY))
    removed = kernel_cache.prune_cache_folders(current, now=NOW)
    # Newest other keys: touched (0.5 d), 1 d and 2 d, kept whatever their age; of the rest
    # (8, 9, 10 and 30 d) those unchanged for more than 7 days go: all of them.
    assert sorted(removed) == sorted(folders[k] for k in (3, 4, 5, 6))
    left = sorted(p.name for p in root.iterdir())
    assert left == sorted([current.name, folders[1].name, folders[2].name, touched.name, "notes",
                           "numba0.68.1-0.1.0-xyz", "numba0.68.1-0.1.0-00000000000000aa.txt",
                           "numba0.68.1-0.1.0-00000000000000bb"])  # fmt: skip
    assert (elsewhere / "sim").is_dir()
    # Without the newest-3 rule: young folders stay; 6.2 days later 1 d and 2 d are stale
    # (7.2 and 8.2 days), touched is not (6.7 days since its kernel was saved).
    assert kernel_cache.prune_cache_folders(current, now=NOW, keep_newest=0) == []
    later = kernel_cache.prune_cache_folders(current, now=NOW + 6.2 * DAY, keep_newest=0)
    assert sorted(later) == sorted([folders[1], folders[2]]) and touched.exists()


def test_a_new_key_prunes_the_stale_folders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    locator = kernel_cache.SourceKeyedLocator
    monkeypatch.setattr(locator, "folder", locator.folder)  # restored after the test
    root, now = tmp_path / "scanvib", time.time()
    stale = [_folder(root, k, 10.0 * k, now=now) for k in (1, 2, 3, 4)]  # 10 … 40 days
    folder = kernel_cache.use_source_keyed_numba_cache()
    assert folder.parent == root and locator.folder == folder and not folder.exists()
    assert [p.exists() for p in stale] == [True, True, True, False]  # the newest 3 stay
    # An existing folder is no new key: nothing is pruned, however stale the others.
    folder.mkdir()
    oldest = _folder(root, 5, 50.0, now=now)
    kernel_cache.use_source_keyed_numba_cache()
    assert oldest.exists() and all(p.exists() for p in stale[:3])
    folder.rmdir()
    kernel_cache.use_source_keyed_numba_cache()  # new again: the one beyond the newest 3 goes
    assert not oldest.exists() and all(p.exists() for p in stale[:3])
