"""A shared tracking server, for real (docs/cluster.md, "Tracking across machines"): a
throw-away PostgreSQL cluster on 127.0.0.1, an ``mlflow server`` backed by it that serves the
artifacts, two sweep drivers at once on one Dask cluster on loopback, and a REST client polling
the server while they run; then every point is in the store exactly once, with its artifacts
downloaded through the server.

PostgreSQL is Debian's ``postgresql`` package and psycopg2 the ``psycopg2-binary`` wheel
(.ci/run installs both). Where either is missing the test is skipped with the reason, except
under CI (``CI`` set), where that is a failure."""

from __future__ import annotations

import csv
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from climbopt.testing.fixtures import PAPER_TOML
from climbopt.tracking.ui import Server, free_port, stop_server

pytest.importorskip("distributed")

pytestmark = [pytest.mark.slow, pytest.mark.faults]

EXPERIMENT = "shared_server"
SPEC = (f'[experiment]\nname = "{EXPERIMENT}"\n[task]\nstride_time = 0.14\n'
        '[phases]\nsegments = 3\n[sweep]\n"task.jump_height" = [0.03, 0.04, 0.05]\n' + PAPER_TOML)
FILES = {"summary.json", "solution.npz", "ipopt.log", "active_constraints.json"}


def _needs(what: str, found: bool) -> None:
    if not found:
        why = f"{what} is not available here"
        if os.environ.get("CI"):
            pytest.fail(f"{why}; CI must run this test (.ci/run installs it)")
        pytest.skip(why)


def _pg_bin() -> Path | None:
    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), reverse=True):
        if (Path(d) / "initdb").is_file():
            return Path(d)
    initdb = shutil.which("initdb")
    return Path(initdb).parent if initdb else None


def _call(cmd: list[str], **kw) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True, stdin=subprocess.DEVNULL, **kw)
    assert r.returncode == 0, f"{' '.join(cmd)}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"


@pytest.fixture(scope="module")
def postgres():
    """A PostgreSQL cluster in a temporary folder, on 127.0.0.1 and a free port, with a
    database ``mlflow`` owned by a role ``mlflow`` (trust authentication: loopback only);
    its SQLAlchemy URI. As root the server runs as the ``postgres`` user (it refuses root)."""
    pg = _pg_bin()
    _needs("PostgreSQL (initdb and pg_ctl: Debian's postgresql package)", pg is not None)
    try:
        import psycopg2  # noqa: F401
    except ImportError:
        _needs("psycopg2 (pip install psycopg2-binary)", False)
    folder = Path(tempfile.mkdtemp(prefix="climbopt-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:
        import pwd

        try:
            pw = pwd.getpwnam("postgres")
        except KeyError:
            _needs("a 'postgres' user to run PostgreSQL as (root may not)", False)
        os.chown(folder, pw.pw_uid, pw.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    port, data = free_port(), folder / "data"
    try:
        _call([*as_user, str(pg / "initdb"), "-D", str(data), "-U", "mlflow", "--auth=trust",
               "-E", "UTF8", "--no-sync"], cwd=folder)
        _call([*as_user, str(pg / "pg_ctl"), "-D", str(data), "-l", str(folder / "pg.log"),
               "-w", "-t", "120", "-o", f"-h 127.0.0.1 -p {port} -k {folder} -F", "start"],
              cwd=folder)
        _call([*as_user, str(pg / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U",
               "mlflow", "mlflow"], cwd=folder)
        # SQLAlchemy 2.1 maps plain postgresql:// to psycopg 3; name the driver installed
        yield f"postgresql+psycopg2://mlflow@127.0.0.1:{port}/mlflow"
    finally:
        subprocess.run([*as_user, str(pg / "pg_ctl"), "-D", str(data), "-m", "immediate",
                        "stop"], capture_output=True, cwd=folder)
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture(scope="module")
def server(postgres, tmp_path_factory):
    """``mlflow server`` on the PostgreSQL store with served artifacts, as docs/cluster.md
    runs it (on 127.0.0.1); (the running server, its artifacts destination)."""
    d = tmp_path_factory.mktemp("mlflow-server")
    port = free_port()
    cmd = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", postgres,
           "--serve-artifacts", "--artifacts-destination", str(d / "artifacts"),
           "--host", "127.0.0.1", "--port", str(port), "--workers", "1"]
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    env.pop("MLFLOW_TRACKING_URI", None)
    with open(d / "server.log", "wb") as log:
        proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    srv = Server(proc, f"http://127.0.0.1:{port}", postgres, d / "server.log")
    try:
        deadline = time.monotonic() + 300  # imports and migrations: slow on a busy machine
        while _get(srv.url + "/health")[0] != 200:
            assert srv.alive(), (d / "server.log").read_text(errors="replace")[-3000:]
            assert time.monotonic() < deadline, "mlflow server did not answer in 300 s"
            time.sleep(0.5)
        yield srv, d / "artifacts"
    finally:
        stop_server(srv)


def _get(url: str, body: dict | None = None) -> tuple[int, dict | str]:
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(url, data=data, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            text = r.read().decode(errors="replace")
            code = r.status
    except urllib.error.HTTPError as exc:
        text, code = exc.read().decode(errors="replace"), exc.code
    except (urllib.error.URLError, OSError) as exc:
        return -1, str(exc)
    try:
        return code, json.loads(text)
    except ValueError:
        return code, text


class Poller(threading.Thread):
    """What the UI asks the server while the sweeps run: the experiment by name, its runs
    (the UI's ajax API and the REST API, in turn) and the page itself."""

    def __init__(self, url: str):
        super().__init__(daemon=True)
        self.url, self.stop = url, threading.Event()
        self.polls, self.errors, self.seen, self.running_seen = 0, [], 0, False

    def run(self) -> None:
        q = urllib.parse.urlencode({"experiment_name": EXPERIMENT})
        while not self.stop.is_set():
            code, exp = _get(f"{self.url}/api/2.0/mlflow/experiments/get-by-name?{q}")
            if code == 200:
                api = "ajax-api" if self.polls % 2 else "api"
                code, res = _get(f"{self.url}/{api}/2.0/mlflow/runs/search",
                                 {"experiment_ids": [exp["experiment"]["experiment_id"]],
                                  "max_results": 1000})
                if code == 200:
                    runs = res.get("runs", [])
                    self.seen = max(self.seen, len(runs))
                    self.running_seen |= any(r["info"]["status"] == "RUNNING" for r in runs)
                else:
                    self.errors.append((code, str(res)[:300]))
            elif not (code == 404 and "RESOURCE_DOES_NOT_EXIST" in str(exp)):
                self.errors.append((code, str(exp)[:300]))
            if self.polls % 5 == 0:
                code, page = _get(self.url + "/")
                if code != 200 or "<html" not in str(page).lower():
                    self.errors.append((code, str(page)[:300]))
            self.polls += 1
            self.stop.wait(0.3)


def _rows(folder: Path) -> list[dict[str, str]]:
    with open(folder / "sweep.csv") as fh:
        return list(csv.DictReader(fh))


def test_two_sweeps_at_once_on_a_postgresql_tracking_server(server, dask_cluster, tmp_path):
    srv, artifacts = server
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "MLFLOW_TRACKING_URI": srv.url,
           "PYTHONPATH": os.pathsep.join([str(root / "plugins"), str(root),
                                          os.environ.get("PYTHONPATH", "")])}
    outs = [tmp_path / "sweep-a", tmp_path / "sweep-b"]
    poller = Poller(srv.url)
    poller.start()
    drivers = [subprocess.Popen([sys.executable, "-m", "climbopt.cli", "sweep", str(spec),
                                 "--scheduler", dask_cluster, "--out", str(out)], env=env,
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True) for out in outs]
    try:
        results = [d.communicate(timeout=600) for d in drivers]
    finally:
        for d in drivers:
            if d.poll() is None:
                d.kill()
        poller.stop.set()
        poller.join(60)
    for d, (_, err) in zip(drivers, results):
        assert d.returncode == 0, err[-3000:]
    assert poller.polls >= 3 and not poller.errors, (poller.polls, poller.errors[:5])
    assert poller.seen >= 1 and poller.running_seen  # it watched the runs as they went

    from mlflow.tracking import MlflowClient

    c = MlflowClient(tracking_uri=srv.url)
    exp = c.get_experiment_by_name(EXPERIMENT)
    runs = c.search_runs([exp.experiment_id], max_results=1000)
    assert all(r.info.status == "FINISHED" for r in runs), [r.info.status for r in runs]
    by_name: dict[str, list] = {}
    for r in runs:
        by_name.setdefault(r.data.tags.get("mlflow.runName"), []).append(r)
    assert all(len(v) == 1 for v in by_name.values()), {k: len(v) for k, v in by_name.items()}
    rows_of = {out: _rows(out) for out in outs}
    assert len(runs) == sum(1 + len(rows) for rows in rows_of.values())  # nothing else
    for out, rows in rows_of.items():
        (parent,) = by_name[out.name]
        assert parent.data.tags.get("climbopt.kind") == "sweep"
        got = tmp_path / "dl" / out.name
        c.download_artifacts(parent.info.run_id, "sweep.csv", str(got))
        assert (got / "sweep.csv").read_bytes() == (out / "sweep.csv").read_bytes()
        assert len(rows) == 3 and {r["status"] for r in rows} <= {"optimal", "infeasible"}
        for row in rows:
            folder = Path(row["folder"])
            (child,) = by_name[f"{out.name}/{folder.name}"]
            assert child.data.tags["mlflow.parentRunId"] == parent.info.run_id
            assert child.data.tags["climbopt.spec_hash"] == row["spec_hash"]
            assert child.info.artifact_uri.startswith("mlflow-artifacts:"), \
                child.info.artifact_uri  # served: the client never wrote the destination
            dl = tmp_path / "dl" / child.info.run_id
            c.download_artifacts(child.info.run_id, "", str(dl))
            assert FILES <= {p.name for p in dl.iterdir()}, list(dl.iterdir())
            for name in FILES:
                assert (dl / name).read_bytes() == (folder / name).read_bytes(), name
            assert list(artifacts.rglob(f"{child.info.run_id}/artifacts/summary.json"))
    # the same points on the same cluster: the two drivers agree bit for bit
    a, b = (rows_of[o] for o in outs)
    assert [(r["status"], r["cot"]) for r in a] == [(r["status"], r["cot"]) for r in b]
    # and the store really is PostgreSQL
    import psycopg2

    dsn = srv.store.replace("postgresql+psycopg2://", "postgresql://")
    con = psycopg2.connect(dsn)
    try:
        with con.cursor() as cur:
            cur.execute("select status, count(*) from runs group by status")
            assert dict(cur.fetchall()) == {"FINISHED": len(runs)}
    finally:
        con.close()
