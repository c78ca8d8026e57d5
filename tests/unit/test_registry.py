"""The plugin registry: entry-point loading, CLIMBOPT_PLUGINS, and clear errors for a plugin that
fails to import or registers a name already taken (the others still load)."""

from __future__ import annotations

import sys
import types
from importlib.metadata import PackageNotFoundError, version

import pytest

import climbopt
from climbopt import hookimpl
from climbopt.cli import main
from climbopt.plugin import registry as reg_mod
from climbopt.plugin.interfaces import Morphology, PhaseSequence


class _Dist:
    def __init__(self, name, version):
        self.name, self.version = name, version


class _EP:
    """An entry point of a fake installed package."""

    def __init__(self, name, value, dist=("fake-pkg", "9.9")):
        self.name, self.value, self.group = name, value, reg_mod.GROUP
        self.dist = _Dist(*dist)

    def load(self):
        import importlib

        return importlib.import_module(self.value)


def _with_fakes(monkeypatch, fakes, selected):
    real = list(reg_mod.entry_points(group=reg_mod.GROUP))
    monkeypatch.setattr(reg_mod, "entry_points", lambda group: [*real, *fakes])
    monkeypatch.setenv("CLIMBOPT_PLUGINS", selected)


def _module(monkeypatch, name, **hooks):
    mod = types.ModuleType(name)
    for k, v in hooks.items():
        setattr(mod, k, v)
    monkeypatch.setitem(sys.modules, name, mod)
    return mod


def test_plugin_that_fails_to_import_is_reported_and_others_load(monkeypatch):
    _with_fakes(monkeypatch, [_EP("broken", "climbopt_no_such_module_xyz",
                                  ("climbopt-broken", "1.2"))], "tail,casadi,broken")
    reg = reg_mod.load_registry()
    assert reg.names("morphology") == ["tail"] and reg.names("backend") == ["casadi"]
    [msg] = reg.problems
    assert "'broken'" in msg and "'climbopt-broken'" in msg and "failed to import" in msg
    assert "climbopt_no_such_module_xyz" in msg


def test_duplicate_name_is_reported_and_the_first_kept(monkeypatch):
    class FakeTail(Morphology):
        name = "tail"

    _module(monkeypatch, "climbopt_fake_dup",
            climbopt_morphologies=hookimpl(lambda: [FakeTail]))
    _with_fakes(monkeypatch, [_EP("dup", "climbopt_fake_dup", ("climbopt-dup", "0.3"))],
                "tail,dup")
    reg = reg_mod.load_registry()
    assert reg.get("morphology", "tail") is not FakeTail
    assert reg.info("morphology", "tail").package == "climbopt"
    [msg] = reg.problems
    for word in ("'dup'", "'climbopt-dup'", "'tail'", "already registered", "'climbopt'"):
        assert word in msg, msg


def test_hook_that_raises_is_reported_and_other_hooks_of_the_module_load(monkeypatch):
    class Seq(PhaseSequence):
        name = "fake-seq"

        def phases(self):
            return ()

    def bad():
        raise RuntimeError("boom")

    _module(monkeypatch, "climbopt_fake_raises", climbopt_morphologies=hookimpl(bad),
            climbopt_phase_sequences=hookimpl(lambda: [Seq]))
    _with_fakes(monkeypatch, [_EP("raises", "climbopt_fake_raises", ("climbopt-raises", "1"))],
                "tail,raises")
    reg = reg_mod.load_registry()
    assert reg.names("phases") == ["fake-seq"] and reg.names("morphology") == ["tail"]
    [msg] = reg.problems
    assert "'raises'" in msg and "'climbopt-raises'" in msg and "boom" in msg


def test_climbopt_plugins_selects_entry_points(monkeypatch):
    monkeypatch.setenv("CLIMBOPT_PLUGINS", " tail , cot ")
    reg = reg_mod.load_registry()
    assert {k: reg.names(k) for k in reg.plugins} == {
        "morphology": ["tail"], "phases": [], "objective": ["cot"], "transcription": [],
        "backend": []}
    assert reg.problems == []


def test_unknown_plugin_name_lists_the_registered_ones():
    with pytest.raises(climbopt.errors.SpecError) as exc:
        reg_mod.registry().get("morphology", "no-such-morphology")
    assert exc.value.field == "morphology.name" and "tail" in exc.value.message


def test_suite_is_isolated_from_stray_plugins():
    """tests/conftest.py chooses the entry points: every loaded plugin comes from one of them."""
    import os

    from conftest import BUILTIN_PLUGINS

    chosen = set(BUILTIN_PLUGINS.split(","))
    assert os.environ["CLIMBOPT_PLUGINS"] == os.environ.get("CLIMBOPT_TEST_PLUGINS",
                                                            BUILTIN_PLUGINS)
    reg = reg_mod.registry()
    for table in reg.plugins.values():
        for info in table.values():
            assert info.entry_point in chosen, info


def _example_version():
    try:
        return version("climbopt-displaced-joints")
    except PackageNotFoundError:
        pytest.skip("pip install -e examples/climbopt-displaced-joints")


def test_plugins_command_shows_the_example_package(capsys):
    ver = _example_version()
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    rows = [line.split() for line in out.splitlines()]
    # "name" and "package" columns may run together when a name is long: match by substrings
    for kind, name in (("morphology", "displaced-joints"),
                       ("phases", "stance-tailoff-flight-stance")):
        line = next(line for line in out.splitlines() if line.split()[0] == kind
                    and name in line)
        assert "climbopt-displaced-joints" in line and line.rstrip().endswith(ver), line
    assert any(r[:2] == ["morphology", "tail"] and "climbopt" in r for r in rows)
    info = reg_mod.registry().info("morphology", "displaced-joints")
    assert (info.package, info.version, info.entry_point) == (
        "climbopt-displaced-joints", ver, "displaced_joints")
