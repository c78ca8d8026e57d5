"""Pieces of the fault handling that need no solve and no subprocess: output-folder checks,
confinement, atomic writes, experiment names, IPOPT's option documentation parsed, the
interrupt flag."""

from __future__ import annotations

import os
import signal

import pytest

from climbopt.errors import SpecError
from climbopt.problem.spec import check_experiment_name
from climbopt.runs import files, interrupt

pytestmark = pytest.mark.faults  # the fault suite (.ci/run also runs its slow part)


def test_check_writable(tmp_path):
    assert files.check_writable(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    (tmp_path / "f").write_text("x")
    for bad in (tmp_path / "f", tmp_path / "f" / "run", "/proc/x", "/sys/y/z", "/dev/null/x"):
        with pytest.raises(SpecError) as e:
            files.check_writable(bad)
        assert e.value.field == "--out"
    assert not (tmp_path / "a").exists()  # nothing created


def test_confined(tmp_path):
    assert files.confined(tmp_path, "x", "y") == tmp_path / "x" / "y"
    for parts in (("..", "x"), ("/etc",), ("a", "..", "..", "b")):
        with pytest.raises(ValueError):
            files.confined(tmp_path, *parts)


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "summary.json"
    files.write_json(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with files.atomic(target) as tmp:
            tmp.write_text('{"a": ')
            raise RuntimeError("disk full")
    assert target.read_text() == '{\n  "a": 1\n}'
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]


@pytest.mark.parametrize("name", ["nominal", "jump_height_1w", "a.b-c+d=e f", "x" * 100])
def test_good_experiment_names(name):
    assert check_experiment_name(name) == name


@pytest.mark.parametrize("name", ["", " ", "../x", "/abs", "a/b", "a\\b", "a..b", ".", ".x",
                                  "a\0b", "x" * 101, "a\nb", "it's", " lead", "trail "])
def test_bad_experiment_names(name):
    with pytest.raises(SpecError) as e:
        check_experiment_name(name)
    assert e.value.field == "experiment.name"


DOC = r"""
\anchor OPT_max_iter
<strong>max_iter</strong>: Maximum number of iterations.
<blockquote>
 The valid range for this integer option is 0 &le; max_iter and its default value is 3000.
</blockquote>

\anchor OPT_tol
<strong>tol</strong>: Desired convergence tolerance (relative).
<blockquote>
 The valid range for this real option is 0 &lt; tol and its default value is 10<sup>-08</sup>.
</blockquote>

\anchor OPT_print_level
<strong>print_level</strong>: Output verbosity level.
<blockquote>
 The valid range for this integer option is 0 &le; print_level &le; 12 and its default value is 5.
</blockquote>

\anchor OPT_mu_strategy
<strong>mu_strategy</strong>: Update strategy for barrier parameter.
<blockquote>
 The default value for this string option is "monotone".

Possible values:
 - monotone: use the monotone (Fiacco-McCormick) strategy
 - adaptive: use the adaptive update strategy
</blockquote>
> "print_time"          [OT_BOOL]      "print information about execution time."
"""


def test_ipopt_documentation_parsed():
    from climbopt_plugins.backends.ipopt import _parse

    got = _parse(DOC)
    ip = got["ipopt"]
    assert ip["max_iter"] == {"type": "integer", "lo": 0.0, "lo_strict": False}
    assert ip["tol"] == {"type": "real", "lo": 0.0, "lo_strict": True}
    assert ip["print_level"]["hi"] == 12.0 and not ip["print_level"]["hi_strict"]
    assert ip["mu_strategy"] == {"type": "string", "values": ["monotone", "adaptive"]}
    assert got["nlpsol"] == {"print_time": "OT_BOOL"}


def test_ipopt_option_values_checked(monkeypatch):
    from climbopt_plugins.backends import ipopt

    monkeypatch.setattr(ipopt, "_OPTIONS", _parse_into(ipopt))
    ok = [("max_iter", 0), ("tol", 1e-6), ("tol", 1), ("print_level", 12),
          ("mu_strategy", "Adaptive")]
    bad = [("max_itr", 1), ("max_iter", -5), ("max_iter", "many"), ("max_iter", 2.5),
           ("max_iter", True), ("tol", 0), ("print_level", 13), ("mu_strategy", "fast"),
           ("mu_strategy", 1)]
    for k, v in ok:
        ipopt.check_ipopt_option(k, v, f"backend.options.{k}")
    for k, v in bad:
        with pytest.raises(SpecError) as e:
            ipopt.check_ipopt_option(k, v, f"backend.options.{k}")
        assert e.value.field == f"backend.options.{k}"


def _parse_into(ipopt):
    return {**ipopt._parse(DOC)["ipopt"], **ipopt.UNDOCUMENTED}


def test_interrupt_flag_survives_a_swallowed_exception():
    before = signal.getsignal(signal.SIGTERM)
    with interrupt.handling():
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            signal.pthread_sigmask(signal.SIG_BLOCK, [])  # a point where handlers run
        except KeyboardInterrupt:
            pass  # as C code would swallow it
        assert interrupt.received() == signal.SIGTERM
        with pytest.raises(interrupt.Interrupted) as e:
            interrupt.check()
        assert "SIGTERM" in e.value.reason
    assert signal.getsignal(signal.SIGTERM) == before


def _deliver(sig: int) -> None:
    os.kill(os.getpid(), sig)
    signal.pthread_sigmask(signal.SIG_BLOCK, [])  # a point where handlers run


def test_a_signal_while_the_run_ends_is_recorded_except_in_abortable_waits():
    with interrupt.handling():
        with pytest.raises(interrupt.Interrupted):
            _deliver(signal.SIGINT)
        _deliver(signal.SIGTERM)  # the run is ending: recorded, not raised
        assert interrupt.received() == signal.SIGINT
        with pytest.raises(interrupt.Interrupted) as e:  # the recorded one cuts a wait short
            with interrupt.abortable():
                raise AssertionError("not reached")
        assert e.value.signum == signal.SIGTERM
        with pytest.raises(interrupt.Interrupted):
            with interrupt.abortable():
                _deliver(signal.SIGINT)
        _deliver(signal.SIGINT)  # outside the wait: recorded again
    with interrupt.handling():  # a new run starts afresh
        assert interrupt.received() is None
        with interrupt.abortable():
            pass


def test_an_interrupt_caught_inside_exec_still_exits_with_climbopts_status(tmp_path):
    """CPython marks a KeyboardInterrupt that leaves exec()'d code (dataclasses and other
    libraries exec code while they are imported) as unhandled even when it is caught later,
    and then exits by SIGINT instead of with the status main() returned. Ctrl-C during the
    imports must still exit 3."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    (tmp_path / "interrupted_in_exec.py").write_text(
        "import sys\nfrom climbopt import cli\n\n"
        "def _main(argv=None):\n    exec('raise KeyboardInterrupt')\n\n"
        "cli._main = _main\nsys.exit(cli.main([]))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), str(root / "plugins")])}
    p = subprocess.run([sys.executable, "-m", "interrupted_in_exec"], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 3, (p.returncode, p.stderr)
    assert "climbopt: interrupted" in p.stderr and "Traceback" not in p.stderr
