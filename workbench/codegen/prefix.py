"""A package's C names under a prefix of its own, so that two packages link into one program.

Every global name of a package is under ``cpmpc_`` (and its macros under ``CPMPC_``): two
packages of two designs in one robot program would define the same symbols. With a prefix
``p`` (``workbench codegen --prefix p``) every identifier that starts with ``cpmpc_`` becomes
``p_...`` and every ``CPMPC_...`` becomes ``P_...`` in the package's own C sources and headers
(the step, CasADi's generated code, the data, DAQP's name header and unit, the test programs),
file names excepted: the files keep their names (``cpmpc.h``, ``libcpmpc.a``), the Makefile and
CMakeLists.txt are unchanged, and DAQP's sources (``daqp/``) hold no such name. The default
prefix ``cpmpc`` changes nothing. `tests/c_symbols.py` checks with ``nm`` that every global
symbol of the library is under the prefix.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import SpecError

#: the names of the sources as written
DEFAULT = "cpmpc"
#: a prefix: a C identifier in lower case, short, not ending in "_"
PREFIX = re.compile(r"[a-z][a-z0-9_]{0,23}")
#: ``cpmpc_`` at the start of an identifier that is not a file name (``cpmpc_gen.h``,
#: ``cpmpc_test.c``: an include or a message naming a file keeps it)
_LOWER = re.compile(r"(?<![A-Za-z0-9_])cpmpc_(?![A-Za-z0-9_]*\.(?:c|h|o|a|so|bin|json)\b)")
_UPPER = re.compile(r"(?<![A-Za-z0-9_])CPMPC_")


def check_prefix(prefix: str, source: str = "<command line>") -> str:
    """The prefix, or a SpecError naming ``--prefix`` and what a prefix may be."""
    if not isinstance(prefix, str) or not PREFIX.fullmatch(prefix) or prefix.endswith("_"):
        raise SpecError(source, "--prefix", "a C identifier in lower case: a letter, then up "
                        "to 23 letters, digits or _ (not ending in _), e.g. walker_c", prefix)
    return prefix


def rename(text: str, prefix: str) -> str:
    """text with ``cpmpc_`` identifiers under ``prefix_`` and ``CPMPC_`` under ``PREFIX_``."""
    return _UPPER.sub(prefix.upper() + "_", _LOWER.sub(prefix + "_", text))


def apply_prefix(d: Path, prefix: str) -> list[str]:
    """Rename the C names of the package written in d (its top-level .c and .h files);
    returns the files changed. Nothing for the default prefix."""
    if prefix == DEFAULT:
        return []
    changed = []
    for f in sorted(d.iterdir()):
        if f.is_file() and f.suffix in (".c", ".h"):
            text = f.read_text()
            new = rename(text, prefix)
            if new != text:
                f.write_text(new)
                changed.append(f.name)
    readme = d / "README.md"
    if readme.exists():
        readme.write_text(readme.read_text() + f"\nThis package was generated with the prefix "
                          f"`{prefix}`: every `cpmpc_` name above is `{prefix}_` in its sources, "
                          f"every `CPMPC_` macro `{prefix.upper()}_` (the files keep their "
                          "names).\n")
    return changed
