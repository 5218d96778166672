"""The names a generated package's library exports, read with ``nm`` (binutils).

Used by the package tests (test_codegen, test_codegen_adapt, test_codegen_timing): a robot's
program links libcpmpc.a beside its other libraries, so every global symbol it defines is
under the ``cpmpc_`` prefix (DAQP's own as ``cpmpc_daqp_<name>``, cpmpc_daqp_names.h), and
every function of the sources this project writes is declared in the public header cpmpc.h
(CasADi's generated functions are declared in cpmpc_gen.h, DAQP's in its headers).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

#: objects whose functions another header declares: CasADi's generated code (cpmpc_gen.h)
OTHER_HEADER = {"cpmpc_gen.o"}


def defined_symbols(lib: Path) -> dict[str, list[tuple[str, str]]]:
    """Object file -> its defined global symbols (type letter, name), from ``nm``."""
    out = subprocess.run(["nm", "-g", "--defined-only", str(lib)], capture_output=True,
                         text=True, check=True).stdout
    objs: dict[str, list[tuple[str, str]]] = {}
    obj = None
    for line in out.splitlines():
        if line.endswith(":") and not line.startswith(" "):
            obj = line[:-1]
            objs[obj] = []
        parts = line.split()
        if obj and len(parts) == 3:
            objs[obj].append((parts[1], parts[2]))
    return objs


def symbol_problems(pkg: Path) -> list[str]:
    """What libcpmpc.a (built in pkg) exports outside the rules above, one line each (the
    prefix: the package's, ``cpmpc`` unless generated with another)."""
    import json

    prefix = json.loads((pkg / "cpmpc_package.json").read_text()).get("prefix", "cpmpc")
    objs = defined_symbols(pkg / "libcpmpc.a")
    header = (pkg / "cpmpc.h").read_text()
    bad = []
    for obj, syms in objs.items():
        for kind, name in syms:
            if not name.startswith(f"{prefix}_"):
                bad.append(f"{obj}: {name} is not under the {prefix}_ prefix")
            elif (kind == "T" and obj not in OTHER_HEADER
                  and not name.startswith(f"{prefix}_daqp_")
                  and not re.search(rf"\b{re.escape(name)}\s*\(", header)):
                bad.append(f"{obj}: function {name} is not declared in cpmpc.h")
    return bad


def have_nm() -> bool:
    return shutil.which("nm") is not None


def check_library(path: Path, make) -> None:
    """Build libcpmpc.a in the package at path with the session's flags (``make(path, target)``
    -> (returncode, output): the test module's own, -Werror included), assert the rules above
    (DAQP's names under cpmpc_daqp_, never bare), and clean the build."""
    from workbench.codegen.build import cflags

    rc, out = make(path, "libcpmpc.a")
    assert rc == 0, out
    assert "-Werror" in cflags()
    import json

    prefix = json.loads((path / "cpmpc_package.json").read_text()).get("prefix", "cpmpc")
    names = [n for syms in defined_symbols(path / "libcpmpc.a").values() for _, n in syms]
    assert f"{prefix}_daqp_setup_daqp" in names or not (path / "daqp").is_dir()
    assert "setup_daqp" not in names
    assert symbol_problems(path) == []
    make(path, "clean")
