"""Sweeps on Dask (docs/cluster.md): a LocalCluster of two worker processes and a separately
started ``dask scheduler`` + ``dask worker`` on 127.0.0.1 give the same per-point CoT as the
local loky backend; a bad address exits 2 and writes nothing; what cannot be pickled, a foreign
climbopt version and a dead worker are reported clearly."""

from __future__ import annotations

import csv
import os
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from climbopt.cli import main  # noqa: E402
from climbopt.errors import SpecError  # noqa: E402
from climbopt.studies.executor import DaskExecutor, is_worker_death  # noqa: E402
from climbopt.testing.fixtures import PAPER_TOML  # noqa: E402
from climbopt.tracking.ui import free_port  # noqa: E402

SPEC = ('[experiment]\nname = "sweep3dask"\n[task]\nstride_time = 0.14\n'
        '[phases]\nsegments = 4\n'
        '[sweep]\n"task.jump_height" = [0.03, 0.04, 0.05]\n' + PAPER_TOML)  # all three feasible
SAME = ("index", "chain", "warm_from", "task.jump_height", "status", "cot", "iterations")


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "sweep.csv") as fh:
        return list(csv.DictReader(fh))


def _same(rows):
    return [{k: r[k] for k in SAME} for r in rows]


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("dask") / "s.toml"
    p.write_text(SPEC)
    return p


@pytest.fixture(scope="module")
def local_rows(spec_file, tmp_path_factory):
    """The reference: the same sweep on the local joblib (loky) backend with two workers."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    assert main(["sweep", str(spec_file), "--jobs", "2", "--no-track", "--out", str(out)]) == 0
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["optimal"] * 3
    return rows


def test_local_cluster_gives_the_same_cot(spec_file, local_rows, tmp_path):
    out = tmp_path / "lc"
    assert main(["sweep", str(spec_file), "--scheduler", "local", "--jobs", "2", "--no-track",
                 "--out", str(out)]) == 0
    assert _same(_rows(out)) == _same(local_rows)  # CoT bit for bit, as text


def test_separate_scheduler_gives_the_same_cot_and_the_driver_logs(spec_file, local_rows,
                                                                     dask_cluster, tmp_path,
                                                                     monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    out = tmp_path / "remote"
    assert main(["sweep", str(spec_file), "--scheduler", dask_cluster, "--jobs", "2",
                 "--out", str(out)]) == 0
    assert _same(_rows(out)) == _same(local_rows)
    from climbopt.tracking.store import client

    c = client(uri)
    runs = c.search_runs([c.get_experiment_by_name("sweep3dask").experiment_id])
    parent = [r for r in runs if r.data.tags.get("climbopt.kind") == "sweep"]
    assert len(parent) == 1
    kids = [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parent[0].info.run_id]
    assert sorted(k.data.tags["status"] for k in kids) == ["optimal"] * 3


def test_bad_address_exits_2_and_writes_nothing(spec_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("climbopt.studies.executor.CONNECT_TIMEOUT", 2.0)
    out = tmp_path / "out"
    t0 = time.perf_counter()
    assert main(["sweep", str(spec_file), "--scheduler", f"tcp://127.0.0.1:{free_port()}",
                 "--no-track", "--out", str(out)]) == 2
    assert time.perf_counter() - t0 < 15
    assert "--scheduler" in capsys.readouterr().err
    assert not out.exists()


def _boom():
    raise RuntimeError("boom in the worker")


def test_submit_refuses_what_cannot_be_pickled(dask_cluster):
    from climbopt.studies.sweep import solve_point

    with DaskExecutor(dask_cluster) as ex:
        assert ex.workers == 2
        with pytest.raises(SpecError) as ei:  # refused before it reaches Dask, not a hang
            ex.submit(solve_point, threading.Lock(), "/somewhere/point-0007-abcdef12", None)
        assert "point-0007" in ei.value.field and "cannot be sent" in ei.value.message
        assert ex.submit(pow, 2, 10).result(timeout=30) == 1024  # the executor still works
        exc = ex.submit(_boom).exception(timeout=30)  # the point's own error, not a death
        assert isinstance(exc, RuntimeError) and not is_worker_death(exc)


def test_version_mismatch_fails_at_connect(dask_cluster, monkeypatch):
    import climbopt

    monkeypatch.setattr(climbopt, "__version__", "0.0.0+other")
    with pytest.raises(SpecError) as ei:
        DaskExecutor(dask_cluster)
    msg = ei.value.message
    assert ei.value.field == "--scheduler"
    assert "scheduler: climbopt" in msg and msg.count("worker tcp://") == 2


def test_dead_worker_counts_as_killed(dask_cluster):
    """A worker that dies under its task (the scheduler allows no retries here)."""
    with DaskExecutor(dask_cluster) as ex:
        exc = ex.submit(os._exit, 1).exception(timeout=60)
        ex.client.wait_for_workers(2, timeout=30)  # the nanny has restarted it
    assert is_worker_death(exc), repr(exc)
