"""Where a run happened and with what: the machine's description and the code's version.

A base module (beside `workbench.errors` and `workbench.tomlio`): it imports no layer, so the
study runner (each store's ``machine`` and ``version``), the command line (``--version``) and the
benchmarks (`benchmarks/common.py`: the machine line of every results file) share the one
description. It touches ``/proc/cpuinfo``, the libraries it names (imported to read their
versions) and ``git rev-parse`` for the commit of the source tree.
"""

from __future__ import annotations

import importlib
import logging
import os
import platform
import socket
import subprocess
from pathlib import Path

import workbench

log = logging.getLogger(__name__)
#: the libraries whose versions `machine_info` records
VERSIONED = ("numpy", "casadi", "dartpy")


def project_version() -> str:
    """The package version, with the git commit of the source tree when there is one."""
    here = Path(workbench.__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return workbench.__version__
    return f"{workbench.__version__}+g{sha}" if sha else workbench.__version__


def machine_info() -> dict:
    """Where the run happened: host, CPU model, cores, OS, Python and key library versions (each
    `library_version`)."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError as err:
        log.debug("no /proc/cpuinfo (%s): the CPU is named by platform, %r", err, cpu)
    info = {
        "host": socket.gethostname(),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "os": platform.platform(),
        "python": platform.python_version(),
    }
    for mod in VERSIONED:
        info[mod] = library_version(mod)
    return info


def library_version(mod: str) -> str:
    """The version of an installed library; "not installed" when there is no such module;
    "broken (Type: message)" when it is installed but fails to import (logged as a warning:
    the run goes on, the jobs that need it fail with the reason)."""
    try:
        module = importlib.import_module(mod)
    except ModuleNotFoundError as err:
        if err.name != mod:  # the library is there, one of its own imports is missing
            return _broken(mod, err)
        return "not installed"
    except Exception as err:  # noqa: BLE001 - any failure of a broken install is reported
        return _broken(mod, err)
    return str(getattr(module, "__version__", "unknown"))


def _broken(mod: str, err: BaseException) -> str:
    why = f"{type(err).__name__}: {' '.join(str(err).split())}"
    log.warning("%s is installed but fails to import (%s): machine info says broken", mod, why)
    return f"broken ({why})"
