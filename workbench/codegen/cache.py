"""The build cache of compiled MPC steps: one entry per hash of everything the C depends on.

Where: ``$CPMPC_CACHE_DIR`` if set (the CLI's ``--cache-dir`` sets it for every worker), else
``$XDG_CACHE_HOME/cpmpc-workbench``, else ``~/.cache/cpmpc-workbench``. The cache writes only into
a directory it created: a `MARKER` file (a ``CACHEDIR.TAG``, so backup tools skip it) says so,
and an existing non-empty directory without it is refused.

An entry is a directory ``<root>/<key[:2]>/<key>/`` with the built files and a ``manifest.json``
holding the SHA-256 of each file. Concurrent builders of one key serialise on a lock file
(``fcntl.flock``): the first builds into a temporary directory inside the root and renames it
into place (atomic on one file system), the others then find it built. An entry whose manifest
is missing, unreadable or does not match its files (a build killed half-way, a disk error, a
hand edit) is moved aside and rebuilt.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..errors import SpecError

ENV = "CPMPC_CACHE_DIR"
MARKER = "CACHEDIR.TAG"
MARKER_TEXT = ("Signature: 8a477f597d28d172789f06886806bc55\n"
               "# cpmpc-workbench build cache (compiled MPC steps); safe to delete.\n")
MANIFEST = "manifest.json"


def default_root() -> Path:
    """The cache directory: ``$CPMPC_CACHE_DIR``, else the user's cache directory."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cpmpc-workbench"


def stable_key(data: dict) -> str:
    """SHA-256 (hex) of the canonical JSON of ``data``."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


def _file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@dataclass(frozen=True)
class Entry:
    """A built cache entry: its directory, whether this call built it, and the build time [s]."""

    path: Path
    built: bool
    build_s: float


class BuildCache:
    """A directory of built entries, safe for concurrent processes (see the module docstring)."""

    def __init__(self, root: str | Path | None = None):
        self.root = Path(root).expanduser() if root is not None else default_root()
        self._claimed = False

    def _claim(self) -> None:
        """Create the root (with its marker), or check that an existing root is a cache."""
        if self._claimed:
            return
        root = self.root
        if root.exists() and not root.is_dir():
            raise SpecError(ENV, "cache directory", "a directory path (it is a file)", str(root))
        if root.is_dir() and not (root / MARKER).exists() and any(root.iterdir()):
            raise SpecError(ENV, "cache directory", "a new or empty directory, or a cache this "
                            "tool created (it holds no " + MARKER + "): refusing to write there",
                            str(root))
        root.mkdir(parents=True, exist_ok=True)
        if not (root / MARKER).exists():
            (root / MARKER).write_text(MARKER_TEXT)
        self._claimed = True

    def entry_dir(self, key: str) -> Path:
        return self.root / key[:2] / key

    def valid(self, path: Path) -> bool:
        """Whether an entry directory is complete: its manifest matches every file it lists."""
        try:
            files = json.loads((path / MANIFEST).read_text())["files"]
            return bool(files) and all(_file_hash(path / name) == digest
                                       for name, digest in files.items())
        except (OSError, ValueError, KeyError, TypeError):
            return False

    def lookup(self, key: str) -> Path | None:
        """The entry of a key if it is built and valid (no lock, no build)."""
        path = self.entry_dir(key)
        return path if path.is_dir() and self.valid(path) else None

    @contextlib.contextmanager
    def _lock(self, key: str):
        lock = self.root / key[:2] / f"{key}.lock"
        lock.parent.mkdir(parents=True, exist_ok=True)
        with open(lock, "a") as f:
            fcntl.flock(f, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(f, fcntl.LOCK_UN)

    def get(self, key: str, build: Callable[[Path], dict | None], meta: dict | None = None
            ) -> Entry:
        """The entry of `key`, built by ``build(tmp_dir)`` if it is missing or broken.

        ``build`` writes the entry's files into the directory it is given (and may return more
        metadata); the manifest is written after it, so an entry without one was never finished.
        """
        found = self.lookup(key)
        if found is not None:
            return Entry(found, False, 0.0)
        self._claim()
        with self._lock(key):
            path = self.entry_dir(key)
            if self.valid(path):  # another process built it while this one waited
                return Entry(path, False, 0.0)
            if path.exists():  # half-written or corrupted: moved aside, then removed
                broken = path.with_name(f".{key}.broken-{os.getpid()}-{time.time_ns()}")
                path.rename(broken)
                shutil.rmtree(broken, ignore_errors=True)
            t0 = time.perf_counter()
            tmp = Path(tempfile.mkdtemp(prefix=f".{key[:12]}.tmp-", dir=path.parent))
            try:
                more = build(tmp)
                more = more if isinstance(more, dict) else {}
                files = {p.name: _file_hash(p) for p in sorted(tmp.iterdir()) if p.is_file()}
                manifest = {"key": key, "files": files, "built": time.strftime(
                    "%Y-%m-%dT%H:%M:%S"), "build_s": time.perf_counter() - t0,
                    **(meta or {}), **more}
                (tmp / MANIFEST).write_text(json.dumps(manifest, indent=1, default=str))
                tmp.rename(path)
            except BaseException:
                shutil.rmtree(tmp, ignore_errors=True)
                raise
            return Entry(path, True, time.perf_counter() - t0)
