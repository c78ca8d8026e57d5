"""The experiment browser end to end (docs/ui.md): a fresh nominal run (few segments) into a
temporary store, ``climbopt.tracking.ui.start_server`` on a free loopback port, Debian's chromium
(headless, driven by selenium through Debian's chromedriver) reading the rendered page.

Not skipped: without chromium the test fails and says how to install it (CI does, .ci/run).
The run page's screenshot is kept in the test's tmp dir and copied to bench/out/.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from climbopt.cli import main
from climbopt.testing.fixtures import PAPER_SETS, cli_sets
from climbopt.tracking.ui import free_port, start_server, stop_server

REPO = Path(__file__).resolve().parents[2]
NOMINAL = REPO / "runs" / "paper" / "nominal.toml"
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
INSTALL = ("as root: apt-get update && apt-get install -y chromium chromium-driver; "
           "and .venv/bin/pip install -e '.[test]' (selenium); .ci/run does both")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--window-size=1600,1000")
WAIT = 60  # s, for the single-page app to fetch and render


def _browser(profile: Path):
    for exe in (CHROMIUM, CHROMEDRIVER):
        if not os.access(exe, os.X_OK):
            pytest.fail(f"{exe} is missing: the browser test needs Debian's chromium and "
                        f"chromium-driver ({INSTALL})")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.options import Options
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.fail(f"selenium is missing ({INSTALL})")
    opts = Options()
    opts.binary_location = CHROMIUM
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")  # a new, empty profile every time
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    driver.set_page_load_timeout(WAIT)
    return driver


def _body(driver) -> str:
    from selenium.webdriver.common.by import By

    return driver.find_element(By.TAG_NAME, "body").text


def _wait_text(driver, text: str, what: str) -> str:
    from selenium.common.exceptions import StaleElementReferenceException, TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    try:
        WebDriverWait(driver, WAIT, poll_frequency=0.25,
                      ignored_exceptions=(StaleElementReferenceException,)).until(
            lambda d: text in _body(d))
    except TimeoutException:
        raise AssertionError(f"{what}: {text!r} not shown within {WAIT} s at "
                             f"{driver.current_url}; page text:\n{_body(driver)[:3000]}") from None
    return _body(driver)


@pytest.fixture
def fresh_run(tmp_path, monkeypatch):
    """A real, fast solve of the nominal spec into a temporary sqlite store."""
    monkeypatch.chdir(tmp_path)
    store = f"sqlite:///{tmp_path / 'mlflow.db'}"
    monkeypatch.setenv("MLFLOW_TRACKING_URI", store)
    code = main(["run", str(NOMINAL), "--out", str(tmp_path / "run"),
                 "--set", "phases.segments=4", "--set", "task.jump_height=0.04",
                 "--set", "task.stride_time=0.14", "--set", "experiment.name=browser-test",
                 *cli_sets(PAPER_SETS)])
    assert code == 0
    from climbopt.tracking.store import client

    c = client(store)
    exp = c.get_experiment_by_name("browser-test")
    (run,) = c.search_runs([exp.experiment_id])
    return store, exp.experiment_id, run


def test_ui_lists_the_run_with_cot_and_trajectory(fresh_run, tmp_path):
    store, exp_id, run = fresh_run
    cot = run.data.metrics["cot"]
    server = start_server(store, port=free_port(), log=tmp_path / "mlflow-server.log")
    driver = None
    try:
        assert server.url.startswith("http://127.0.0.1:")
        driver = _browser(tmp_path / "chromium-profile")
        # the experiment list
        driver.get(f"{server.url}/#/experiments")
        _wait_text(driver, "browser-test", "experiment list")
        # the run page: the metrics table has cot and its value
        driver.get(f"{server.url}/#/experiments/{exp_id}/runs/{run.info.run_id}")
        text = _wait_text(driver, "\ncot\n", "run page metrics")
        lines = text.split("\n")
        shown = lines[lines.index("cot") + 1]
        assert math.isclose(float(shown), cot, rel_tol=1e-6), (shown, cot)
        from selenium.webdriver.common.by import By

        cell = driver.find_element(By.XPATH, "//*[normalize-space(text())='cot']")
        driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", cell)
        time.sleep(0.5)
        shot = tmp_path / "ui_run_page.png"
        assert driver.save_screenshot(str(shot))
        # the artifacts: trajectory.png is listed, and opens as an image the server serves
        driver.get(f"{server.url}/#/experiments/{exp_id}/runs/{run.info.run_id}/artifacts")
        _wait_text(driver, "trajectory.png", "artifact list")
        driver.find_element(By.XPATH, "//*[normalize-space(text())='trajectory.png']").click()
        from selenium.webdriver.support.ui import WebDriverWait

        _wait_text(driver, "Path: ", "trajectory.png preview")
        # the preview is a blob image of the file's own size (the figure as the server sent it)
        png = (tmp_path / "run" / "trajectory.png").read_bytes()
        size = [int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")]
        sizes = ("return Array.from(document.images).filter(i => i.complete)"
                 ".map(i => [i.naturalWidth, i.naturalHeight])")
        WebDriverWait(driver, WAIT, poll_frequency=0.25).until(
            lambda d: size in d.execute_script(sizes),
            message=f"no {size[0]}x{size[1]} trajectory.png image rendered")
        time.sleep(0.5)
        assert driver.save_screenshot(str(tmp_path / "ui_run_artifacts.png"))
    finally:
        if driver is not None:
            driver.quit()
        stop_server(server)
    assert not server.alive()
    out = REPO / "bench" / "out"  # git-ignored: for a human to look at
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, out / "ui_run_page.png")
    shutil.copy(tmp_path / "ui_run_artifacts.png", out / "ui_run_artifacts.png")


# -- the command -------------------------------------------------------------------------------
@pytest.mark.parametrize("port", ["0", "70000", "-1", "http"])
def test_ui_bad_port_exits_2(port, capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    try:
        code = main(["ui", "--port", port])
    except SystemExit as exc:  # argparse: not an integer
        code = exc.code
    assert code == 2
    assert "--port" in capsys.readouterr().err


def test_ui_port_in_use_exits_2(capsys, tmp_path, monkeypatch):
    import socket

    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert main(["ui", "--port", str(s.getsockname()[1])]) == 2
    assert "cannot listen" in capsys.readouterr().err


def test_ui_command_serves_and_stops_on_sigint(tmp_path):
    port = free_port()
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp_path / 'mlflow.db'}")
    proc = subprocess.Popen([sys.executable, "-m", "climbopt.cli", "ui", "--port", str(port)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        first = proc.stdout.readline()  # printed once the server answers
        while first and "experiment browser at" not in first:
            first = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}" in first, first
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read(2000).lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    with pytest.raises(OSError):
        urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=2)
