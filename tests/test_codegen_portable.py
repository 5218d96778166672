"""Portable C: the daqp package builds DAQP from the sources it carries, with no prebuilt library,
and passes its own ``make test`` cross-compiled for aarch64 under qemu."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from workbench import codegen
from workbench.config import Design

CROSS_CC = "aarch64-linux-gnu-gcc"
CROSS_AR = "aarch64-linux-gnu-ar"
QEMU = "qemu-aarch64"
#: the target's C library for qemu (Debian's libc6-arm64-cross, pulled in by the cross gcc)
SYSROOT = Path("/usr/aarch64-linux-gnu")
ELF_MACHINE_AARCH64 = 183


#: (tool, Debian package) the cross test needs; .ci/run installs each one (a test checks)
CROSS_TOOLS = ((CROSS_CC, "gcc-aarch64-linux-gnu"), (CROSS_AR, "binutils-aarch64-linux-gnu"),
               (QEMU, "qemu-user"), ("make", "make"), ("cc", "gcc"))
#: the aarch64 C library headers, which gcc-aarch64-linux-gnu only recommends
CROSS_LIBC_DEV = "libc6-dev-arm64-cross"
CI_RUN = Path(__file__).resolve().parents[1] / ".ci" / "run"


def _missing_cross_tools(tmp: Path) -> str | None:
    """Why the cross build cannot run here (None: it can): a tool missing, or the cross
    compiler unable to build a C program that includes the C library (the headers missing)."""
    for tool, pkg in CROSS_TOOLS:
        if shutil.which(tool) is None:
            return f"{tool} not installed (Debian package {pkg}; .ci/run installs it)"
    src = tmp / "probe.c"
    src.write_text("#include <stdio.h>\n#include <math.h>\n"
                   "int main(void) { printf(\"%g\\n\", sqrt(2.0)); return 0; }\n")
    r = subprocess.run([CROSS_CC, "-c", str(src), "-o", str(tmp / "probe.o")],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        return (f"{CROSS_CC} cannot compile against the aarch64 C library (Debian package "
                f"{CROSS_LIBC_DEV}; .ci/run installs it): {r.stderr.strip()[-400:]}")
    return None


def test_ci_installs_every_debian_package_the_cross_test_needs():
    """The cross build's headers: .ci/run installs the aarch64 C library headers beside the cross
    compiler (with --no-install-recommends, gcc-aarch64-linux-gnu alone leaves them out and the
    build stops at bits/libc-header-start.h), and every other package this test probes for."""
    text = CI_RUN.read_text()
    installed = set(re.findall(r'missing="\$missing ([\w.+-]+)"', text))
    assert CROSS_LIBC_DEV in installed, text
    for tool, pkg in CROSS_TOOLS:
        if pkg in ("make", "gcc", "binutils-aarch64-linux-gnu"):
            continue    # on every machine / a dependency of the cross gcc
        assert pkg in installed, (tool, pkg)


def test_daqp_headers_are_the_ones_casadi_generates_against():
    """The shipped DAQP is the API the generated daqp call is compiled for: each header of the
    casadi wheel is byte-identical to the shipped one (the sources are that commit's)."""
    wheel = codegen.CASADI_DIR / "include" / "daqp"
    if not wheel.is_dir():
        pytest.skip(f"this casadi install has no DAQP headers ({wheel})")
    headers = sorted(h.name for h in wheel.glob("*.h") if h.name != "codegen.h")
    assert "api.h" in headers and "types.h" in headers
    for h in headers:
        assert (codegen.DAQP_DIR / h).read_bytes() == (wheel / h).read_bytes(), h
    shipped = {f.name for f in codegen.DAQP_DIR.iterdir()}
    assert {"LICENSE", "api.c", "daqp.c", "auxiliary.c", "factorization.c"} <= shipped
    assert "MIT License" in (codegen.DAQP_DIR / "LICENSE").read_text()


@pytest.fixture(scope="module")
def small_pkg(tmp_path_factory):
    """A daqp package of the hard-terminal design D with few vectors (qemu is slow); every
    status is among them (the crossed-bound and NaN ticks are always added)."""
    if shutil.which("cc") is None or shutil.which("make") is None:
        pytest.skip("needs a C compiler and make")
    d = Design.from_dict({"name": "D_hard", "mpc.schedule": "table2_3", "mpc.terminal": "hard",
                          "mpc.solver": "daqp"}, "test_codegen_portable")
    return codegen.generate_package(d, tmp_path_factory.mktemp("port") / "pkg", "daqp",
                                    n_vectors=150)


def test_package_builds_daqp_from_its_sources(small_pkg):
    p = small_pkg.path
    assert (p / "daqp" / "LICENSE").is_file() and (p / "cpmpc_daqp.c").is_file()
    assert not list(p.rglob("*.a")) and not list(p.rglob("*.so")), "a prebuilt library shipped"
    for f in ("Makefile", "CMakeLists.txt"):
        text = (p / f).read_text()
        assert "no-pie" not in text and "libdaqpstat" not in text and "cpmpc_daqp" in text
    assert small_pkg.test_failed == 0 and small_pkg.test_passed == small_pkg.n_vectors


def test_aarch64_package_passes_its_own_vectors_under_qemu(small_pkg, tmp_path):
    why = _missing_cross_tools(tmp_path)
    if why:
        pytest.skip(why)
    pkg = tmp_path / "pkg"
    shutil.copytree(small_pkg.path, pkg)
    cmd = ["make", "-s", f"CC={CROSS_CC}", f"AR={CROSS_AR}",
           f"RUN={QEMU}" + (f" -L {SYSROOT}" if SYSROOT.is_dir() else ""), "test"]
    if not SYSROOT.is_dir():
        cmd.insert(2, "LDFLAGS=-static")
    r = subprocess.run(cmd, cwd=pkg, capture_output=True, text=True, timeout=900, check=False)
    out = r.stdout + r.stderr
    # make's own output when the cross build or the run fails, not a missing file's error
    assert r.returncode == 0 and (pkg / "cpmpc_test").is_file(), \
        f"make exited {r.returncode}:\n{out[-4000:]}"
    # the test program is an aarch64 executable (ELF e_machine), not a host one
    head = (pkg / "cpmpc_test").read_bytes()[:20]
    assert head[:4] == b"\x7fELF" and int.from_bytes(head[18:20], "little") == \
        ELF_MACHINE_AARCH64
    m = re.search(r"(\d+) passed, (\d+) failed", out)
    assert r.returncode == 0 and m, out
    assert int(m.group(1)) == small_pkg.n_vectors and int(m.group(2)) == 0, out
    # the same statuses as the Python solves: each one exercised
    counts = dict(zip(("ok", "fallback_terminal", "fallback_soft", "failed"),
                      map(int, re.search(r"statuses: ok (\d+), fallback_terminal (\d+), "
                                         r"fallback_soft (\d+), failed (\d+)", out).groups())))
    assert counts == small_pkg.status_counts and min(counts.values()) > 0
    worst = float(re.search(r"max \|P - P_python\| = (\S+) m", out).group(1))
    assert worst <= 1e-9
