"""What a report owns in a study directory, so that a rewrite touches only its own files.

The report writes report.md, report.html, results.csv and the files under figures/ and replay/;
the user may keep their own files there too (a figure of their own in figures/). The paths the
report wrote are listed in `MANIFEST` (one JSON list, relative to the study directory); a
rewrite first removes only those (`remove_previous`), then records what it wrote this time
(`record`): the files under figures/ and replay/ that it wrote (new, or written over). A
directory written before the manifest existed loses nothing: its old figures stay (the new
ones of the same names are written over them, and are the report's from then on).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

log = logging.getLogger(__name__)

#: the list of files the last report wrote, in the study directory
MANIFEST = ".report_files.json"


def _files_under(out_dir: Path, dirs: tuple[str, ...]) -> dict[str, tuple]:
    """relative path -> (inode, size, mtime) of the files under dirs."""
    out = {}
    for d in dirs:
        for p in (out_dir / d).rglob("*") if (out_dir / d).is_dir() else ():
            if not p.is_dir():
                st = p.lstat()
                out[p.relative_to(out_dir).as_posix()] = (st.st_ino, st.st_size, st.st_mtime_ns)
    return out


def remove_previous(out_dir: Path, dirs: tuple[str, ...]) -> dict[str, tuple]:
    """Remove the files of `dirs` the previous report wrote (its manifest), and the
    directories that leaves empty; returns the files left there (the user's) as
    `_files_under` does."""
    try:
        previous = json.loads((out_dir / MANIFEST).read_text())
    except (OSError, ValueError) as err:  # no report here yet, or one older than the manifest
        log.debug("no manifest of a previous report in %s (%s): no file removed", out_dir, err)
        previous = []
    for rel in previous if isinstance(previous, list) else []:
        p = out_dir / rel
        if rel.split("/", 1)[0] in dirs and ".." not in Path(rel).parts and (
                p.is_file() or p.is_symlink()):
            p.unlink()
    for d in dirs:  # the directories the removal emptied, deepest first
        root = out_dir / d
        if root.is_dir():
            for sub in sorted((p for p in root.rglob("*") if p.is_dir()),
                              key=lambda p: len(p.parts), reverse=True):
                if not any(sub.iterdir()):
                    sub.rmdir()
    return _files_under(out_dir, dirs)


def record(out_dir: Path, dirs: tuple[str, ...], users: dict[str, tuple],
           also: list[str]) -> None:
    """Write the manifest: the files of `dirs` now there but the user's untouched ones (as
    `remove_previous` left them), and `also`."""
    now = _files_under(out_dir, dirs)
    own = sorted({k for k, sig in now.items() if users.get(k) != sig} | set(also))
    (out_dir / MANIFEST).write_text(json.dumps(own, indent=0))
