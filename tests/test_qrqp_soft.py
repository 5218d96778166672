"""qrqp's soft fallback QP on crossed rows, and the issue's 9-variable qrqp package (issue 11).

The issue: ``workbench codegen --solver qrqp`` of a 9-variable design (blocking 10x3, 40x2,
160x2, 230x2 ms) failed its ``make test`` on one soft-fallback vector where C and Python
differed by 0.164 m. Why: on the soft QP of a tick with a crossed row (lb > ub, the synthetic
soft vectors cross one row by 2 cm), qrqp cycles. Whether it stops at its iteration limit
(then the chain holds, status 3) or reports "success" at a point centimetres away from the
optimum depends on the last bits of g, and the C (CasADi's generated evaluation of g) and
Python (numpy's) round differently. qrqp is at fault, not the C: daqp solves every one of these
QPs. The packages leave such inputs out of their vectors (`codegen.vectors.is_reliable`: the
reference must agree with daqp and survive +-1e-12 m on the CP and on the ZMP bounds) and list
them by tag in ``cpmpc_package.json`` (and count them in a note of the command).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from workbench.cli import main
from workbench.config import Design
from workbench.mpc import MPCController, Status

ROWS = [(0.01, 3), (0.04, 2), (0.16, 2), (0.23, 2)]
SCHEDULE = {"name": "blocks_10x3-40x2-160x2-230x2", "rows": [
    {"control_period": p, "control_samples": n, "prediction_dt": 0.01, "q": 1.0, "r": 0.1}
    for p, n in ROWS]}


def b9() -> Design:
    return Design.from_dict({"name": "B9", "mpc.schedule": SCHEDULE, "mpc.terminal": "none"},
                            "test_qrqp_soft")


def soft_cost(pb, inp, P) -> float:
    """The soft QP's cost of the plan P with its optimal slacks, from H, g and the rows."""
    qd = pb.numeric(*inp)
    x = np.concatenate([P[:, 0], P[:, 1]])
    ax = qd.A[: pb.n_rows] @ x
    s = np.maximum(np.maximum(qd.lba[: pb.n_rows] - ax, ax - qd.uba[: pb.n_rows]), 0.0)
    return float(0.5 * x @ pb.H_np @ x + qd.g @ x
                 + pb.slack_weight * (s.sum() + 0.5 * s @ s))


def test_qrqp_soft_qp_of_a_crossed_row_fails_or_stops_off_the_optimum_by_round_off():
    d = b9()
    assert d.schedule.n_vars_per_axis == 9
    q, da = MPCController(d, plugin="qrqp"), MPCController(d, plugin="daqp")
    pb, ref = q.solver.problem, q.reference
    limit = off_optimum = flips = n = 0
    for t in np.arange(0.3, 9.0, 0.37):
        base = [np.array(x, float) for x in q.qp_inputs(t, ref.xi([t], t_now=t)[0],
                                                          ref.zmp([t], t_now=t)[0])]
        for r in (6, 9):
            x = [v.copy() for v in base]
            x[4][r], x[5][r] = base[5][r] + 0.02, base[4][r] - 0.02  # crossed by 2 cm
            da.solver.reset()
            best = da.solver.solve(*x)
            assert best.status == Status.FALLBACK_SOFT  # always feasible: daqp solves it
            outcomes = set()
            for eps in (0.0, 1e-13, -1e-13):
                y = [x[0] + eps, *x[1:]]
                q.solver.reset()
                s = q.solver.solve(*y)
                dist = float(np.max(np.abs(s.P - best.P)))
                if s.status == Status.FAILED:
                    assert s.plugin_status.startswith("Maximum number of iterations")
                    limit += 1
                else:
                    assert s.status == Status.FALLBACK_SOFT and s.plugin_status == "success"
                    # daqp's plan is the optimum: qrqp's "success" never costs less
                    gap = soft_cost(pb, y, s.P) - soft_cost(pb, y, best.P)
                    assert gap > -1e-6 * abs(soft_cost(pb, y, best.P)), (t, r, gap)
                    off_optimum += dist > 0.01 and gap > 0
                outcomes.add((int(s.status), round(dist, 4)))
            flips += len(outcomes) > 1
            n += 1
    # qrqp's class, as recorded: most of these QPs end at its iteration limit, some in a
    # "success" more than 1 cm from the optimum, and 1e-13 m on the CP changes the outcome
    assert limit > n, (limit, n)
    assert off_optimum >= 1 and flips >= 1, (off_optimum, flips, n)


STUDY = """
[study]
name = "qrqp9"
stages = ["nominal"]
[base]
mpc.terminal = "none"
[[designs]]
name = "B9"
mpc.schedule = { name = "blocks_10x3-40x2-160x2-230x2", rows = [
    { control_period = 0.01, control_samples = 3, prediction_dt = 0.01, q = 1.0, r = 0.1 },
    { control_period = 0.04, control_samples = 2, prediction_dt = 0.01, q = 1.0, r = 0.1 },
    { control_period = 0.16, control_samples = 2, prediction_dt = 0.01, q = 1.0, r = 0.1 },
    { control_period = 0.23, control_samples = 2, prediction_dt = 0.01, q = 1.0, r = 0.1 },
] }
"""


@pytest.mark.skipif(shutil.which("cc") is None or shutil.which("make") is None,
                    reason="needs a C compiler and make")
def test_the_issues_9_variable_qrqp_package_passes_make_test(tmp_path, capsys):
    """The issue's command on its design: the package builds, its make test passes on every
    vector, and the inputs left out are named: crossed-row soft vectors (qrqp's class above)."""
    study = tmp_path / "qrqp9.toml"
    study.write_text(STUDY)
    out = tmp_path / "pkg"
    assert main(["codegen", str(study), "--design", "B9", "--out", str(out), "--solver",
                 "qrqp"]) == 0
    captured = capsys.readouterr()
    line = captured.out.strip().splitlines()[-1]
    meta = json.loads((out / "cpmpc_package.json").read_text())
    n = meta["n_vectors"]
    assert meta["n_vars"] == 18 and n >= 1000
    assert f"{n} vectors" in line and f"make test: {n} passed, 0 failed" in line, line
    dropped = meta["dropped_unreliable_tags"]
    assert len(dropped) == meta["dropped_unreliable_reference"] > 0
    assert all(tag.startswith("crossed_row") for tag in dropped), dropped
    assert f"note: {len(dropped)} inputs left out of the vectors, no reliable qrqp " \
        "reference" in captured.err, captured.err
    # the soft vectors that stay are tested: C equals Python's qrqp on them
    assert meta["status_counts"]["fallback_soft"] > 0
