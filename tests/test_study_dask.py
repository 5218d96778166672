"""A real Dask LocalCluster on loopback runs a study with the same results as the local pool."""

import pytest

from workbench.study import DaskExecutor, LocalExecutor, Store, parse_study, run_study

TIMING = ("qp_solve_median_us", "qp_solve_max_us", "wall_s")

STUDY = """
[study]
name = "dask_vs_local"
{timeout}
[base]
walk.n_steps = 1
walk.t_final = 0.5
[[designs]]
name = "A"
mpc.schedule = "uniform_40ms_x40"
[[designs]]
name = "C"
mpc.schedule = "table1"
[[scenarios]]
name = "push"
pushes = [{{ t = 0.9, dv = [0.0, 0.1] }}]
"""


def results(out):
    with Store(out) as store:
        return {r.design: r for r in store.rows()}


@pytest.mark.slow
def test_local_cluster_gives_the_local_pool_metrics(tmp_path):
    distributed = pytest.importorskip("distributed")
    local_study = parse_study(STUDY.format(timeout=""), "dask.toml")
    run_study(local_study, tmp_path / "local", LocalExecutor(2), progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        # without a timeout the job runs in the worker; with one, in a child process of it
        for name, timeout in (("dask", ""), ("dask_timeout", "timeout_s = 120")):
            study = parse_study(STUDY.format(timeout=timeout), "dask.toml")
            run_study(study, tmp_path / name, DaskExecutor(cluster.scheduler_address),
                      progress=False)
    local = results(tmp_path / "local")
    assert set(local) == {"A", "C"}
    for name in ("dask", "dask_timeout"):
        remote = results(tmp_path / name)
        assert set(remote) == set(local)
        for design, row in local.items():
            assert remote[design].status == row.status == "ok"
            same = {k: v for k, v in row.metrics.items() if k not in TIMING}
            assert {k: remote[design].metrics[k] for k in same} == same
            trace = tmp_path / name / remote[design].artifacts["trace"]
            assert trace.stat().st_size > 1000  # the artifact came back from the worker
