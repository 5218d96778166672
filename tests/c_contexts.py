"""Two controllers of one generated package in one process: the package's context test.

Used by the package tests (test_codegen, test_codegen_adapt, test_codegen_timing): every
package ships ``cpmpc_ctx_test.c`` (``make test`` runs it too), which steps controller A
through the test vectors in file order and B in reverse order with resets, alone and
interleaved on contexts of their own (``cpmpc_ctx``), and interleaved on one shared state.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path


def ctx_test(path: Path, make) -> dict:
    """Build (``make(path, target)`` -> (returncode, output): the test module's own, with the
    session's flags, -Werror) and run the package's context test program (cpmpc_ctx_test.c:
    controllers A and B, alone, interleaved on contexts of their own, and interleaved on one
    shared state), then clean the build; what it printed, as numbers."""
    rc, out = make(path, "cpmpc_ctx_test")
    assert rc == 0, out
    r = subprocess.run(["./cpmpc_ctx_test", "test_vectors.bin"], cwd=path, capture_output=True,
                       text=True, check=False)
    make(path, "clean")
    text = r.stdout + r.stderr
    calls = re.search(r"contexts: (\d+) calls each; interleaved equal to alone, bit for bit: "
                      r"(\d+) of (\d+) calls", text)
    warm = re.search(r"warm solves: A (\d+) \(alone (\d+)\), B (\d+) \(alone (\d+)\), one shared "
                     r"state (\d+)", text)
    py = re.search(r"differing from Python \(tolerance (\S+)\): (\d+) calls", text)
    size = re.search(r"context: (\d+) of CPMPC_CTX_BYTES = (\d+) bytes", text)
    assert calls and warm and py and size, text
    return {"rc": r.returncode, "passed": "ctx test: passed" in text, "n": int(calls.group(1)),
            "same": int(calls.group(2)), "calls": int(calls.group(3)),
            "warm_a": int(warm.group(1)), "warm_a_alone": int(warm.group(2)),
            "warm_b": int(warm.group(3)), "warm_b_alone": int(warm.group(4)),
            "warm_shared": int(warm.group(5)), "tol": float(py.group(1)),
            "python_bad": int(py.group(2)), "state_bytes": int(size.group(1)),
            "ctx_bytes": int(size.group(2))}



def assert_each_alone(r: dict, n_vectors: int, tol: float) -> None:
    """What every package's context test must show (`ctx_test`'s numbers): it passed, every
    vector was stepped by A and B, each interleaved call gave the bits of the same call alone,
    no call differed from Python beyond tol, each context's warm-started solves equal its count
    alone, and the context's state fits CPMPC_CTX_BYTES."""
    assert r["rc"] == 0 and r["passed"]
    assert r["n"] == n_vectors and r["calls"] == 2 * r["n"] == r["same"]
    assert r["python_bad"] == 0 and r["tol"] == tol
    assert (r["warm_a"], r["warm_b"]) == (r["warm_a_alone"], r["warm_b_alone"])
    assert 0 < r["state_bytes"] <= r["ctx_bytes"]
