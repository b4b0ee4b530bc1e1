"""Studies run the same on a Dask cluster as on this machine's processes."""

import pytest

from microwalk_ros.io.config import load_robot
from microwalk_ros.studies.executor import SCHEDULER_ENV, DaskExecutor, ExecutorError, LocalExecutor, choose_executor
from microwalk_ros.studies.experiment import Condition, Numerics
from microwalk_ros.studies.sweep import grid, run_sweep, write_csv

distributed = pytest.importorskip("distributed")


def _square(x: int) -> int:
    return x * x


@pytest.fixture(scope="module")
def cluster():
    """Two worker processes on localhost, no dashboard."""
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as c:
        yield c


def test_a_sweep_on_a_two_worker_cluster_writes_the_local_sweep_s_csv(cluster, tmp_path):
    cfg = load_robot("proto_80mm")
    conds = grid(Condition(120, 30), [("frequency", [120.0, 130.0])])
    num = Numerics(duration_s=0.6, transient_s=0.2, fast=True)
    local = run_sweep(cfg, conds, num, 2, seed=3, progress=False, runner=LocalExecutor(2))
    runner = choose_executor(scheduler=cluster.scheduler_address)
    try:
        assert isinstance(runner, DaskExecutor) and runner.n_workers() == 2
        remote = run_sweep(cfg, conds, num, 2, seed=3, progress=False, runner=runner)
    finally:
        runner.close()
    write_csv(local, tmp_path / "local.csv")
    write_csv(remote, tmp_path / "dask.csv")
    assert (tmp_path / "local.csv").read_text() == (tmp_path / "dask.csv").read_text()


def test_results_come_back_in_job_order_in_chunks(cluster):
    runner = DaskExecutor(cluster.scheduler_address, chunks_per_worker=3)
    try:
        assert list(runner.imap(_square, list(range(23)))) == [k * k for k in range(23)]
        assert list(runner.imap(_square, [])) == []
    finally:
        runner.close()


def test_the_scheduler_comes_from_the_environment_and_an_unreachable_one_is_one_line(monkeypatch):
    from microwalk_ros.studies import executor as module

    monkeypatch.delenv(SCHEDULER_ENV, raising=False)
    assert isinstance(choose_executor(2), LocalExecutor)
    monkeypatch.setenv(SCHEDULER_ENV, "tcp://127.0.0.1:9")
    monkeypatch.setattr(module, "DaskExecutor", lambda address: ("dask", address))
    assert choose_executor(2) == ("dask", "tcp://127.0.0.1:9")
    assert choose_executor(2, scheduler="tcp://other:8786") == ("dask", "tcp://other:8786")
    monkeypatch.undo()
    with pytest.raises(ExecutorError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        DaskExecutor("tcp://127.0.0.1:9", timeout_s=2).close()  # nothing listens on the discard port


def test_the_sweep_command_takes_a_scheduler(cluster, tmp_path, capsys):
    from microwalk_ros.cli.main import main

    args = ["sweep", "--vary", "amplitude=20,30", "--mc", "1", "--duration", "0.6", "--transient", "0.2", "--no-cache"]
    assert main([*args, "--out", str(tmp_path / "local"), "--workers", "2"]) == 0
    assert main([*args, "--out", str(tmp_path / "dask"), "--scheduler", cluster.scheduler_address]) == 0
    assert "running on the Dask cluster at" in capsys.readouterr().err
    assert (tmp_path / "local" / "sweep.csv").read_text() == (tmp_path / "dask" / "sweep.csv").read_text()
