"""TOML reading for every user-facing file format (study, schedule, robot model).

One place for the ``tomllib`` / ``tomli`` choice (Python 3.10 has no ``tomllib``) and for turning
a missing file or a syntax error into a `SpecError` that names the file.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .errors import SpecError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["tomllib", "loads", "read"]


def loads(text: str, source: str) -> dict:
    """Parse TOML text; a syntax error is a `SpecError` naming ``source``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SpecError(source, "(file)", f"valid TOML ({e})") from None


def read(path: str | Path, source: str | None = None, key: str = "(file)",
         what: str = "an existing TOML file") -> dict:
    """Read and parse a TOML file; a missing file is a `SpecError` at ``key``."""
    path = Path(path)
    src = source or str(path)
    try:
        text = path.read_text()
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        raise SpecError(src, key, what, str(path)) from None
    return loads(text, src)
