"""The plugin registry: entry-point loading, CLIMBOPT_PLUGINS, and clear errors for a plugin that
fails to import or registers a name already taken (the others still load)."""

from __future__ import annotations

import sys
import types
from importlib.metadata import PackageNotFoundError, version

import pluggy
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
    import importlib.util
    import os
    from pathlib import Path

    # this folder's conftest by path: another suite's conftest.py may be first on sys.path
    top = Path(__file__).resolve().parents[1] / "conftest.py"
    spec = importlib.util.spec_from_file_location("_climbopt_tests_conftest", top)
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    BUILTIN_PLUGINS = conf.BUILTIN_PLUGINS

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


# -- pluggy's validation: misspelt, unmarked and mis-signed hook implementations ----------------
def _seq_class(name):
    class Seq(PhaseSequence):
        def phases(self):
            return ()

    Seq.name = name
    return Seq


@pytest.mark.parametrize("hook,expected", [
    ("climbopt_morphology", "unknown hook climbopt_morphology"),
    ("climbopt_phase_sequence", "unknown hook climbopt_phase_sequence"),
])
def test_misspelt_hook_is_a_load_problem_naming_the_plugin(monkeypatch, hook, expected):
    _module(monkeypatch, "climbopt_fake_misspelt", **{hook: hookimpl(lambda: [FakeSeq])})
    _with_fakes(monkeypatch, [_EP("misspelt", "climbopt_fake_misspelt", ("climbopt-ms", "1"))],
                "tail,misspelt")
    reg = reg_mod.load_registry()
    assert reg.names("morphology") == ["tail"] and reg.names("phases") == []
    [msg] = reg.problems
    for word in ("'misspelt'", "'climbopt-ms'", expected, "climbopt_morphologies", "skipped"):
        assert word in msg, msg


def test_hook_without_the_marker_is_a_load_problem(monkeypatch):
    _module(monkeypatch, "climbopt_fake_unmarked", climbopt_phase_sequences=lambda: [FakeSeq])
    _with_fakes(monkeypatch, [_EP("unmarked", "climbopt_fake_unmarked", ("climbopt-um", "1"))],
                "tail,unmarked")
    reg = reg_mod.load_registry()
    assert reg.names("phases") == []
    [msg] = reg.problems
    for word in ("'unmarked'", "'climbopt-um'", "climbopt_phase_sequences",
                 "@climbopt.hookimpl"):
        assert word in msg, msg


def test_hook_with_a_wrong_signature_is_a_load_problem(monkeypatch):
    def climbopt_phase_sequences(config):
        return [FakeSeq]

    _module(monkeypatch, "climbopt_fake_sig",
            climbopt_phase_sequences=hookimpl(climbopt_phase_sequences))
    _with_fakes(monkeypatch, [_EP("sig", "climbopt_fake_sig", ("climbopt-sig", "1"))],
                "tail,sig")
    reg = reg_mod.load_registry()
    assert reg.names("phases") == [] and reg.names("morphology") == ["tail"]
    [msg] = reg.problems
    assert "'sig'" in msg and "'climbopt-sig'" in msg and "config" in msg, msg


def test_hooks_are_called_through_pluggy(monkeypatch):
    """Each plugin's hooks are called through a pluggy hook caller (so pluggy's machinery,
    tracing included, sees them)."""
    calls = []
    real = pluggy.PluginManager.subset_hook_caller

    def spy(self, name, remove_plugins):
        caller = real(self, name, remove_plugins)
        calls.append((name, [i.plugin_name.split(":")[0] for i in caller.get_hookimpls()]))
        return caller

    monkeypatch.setattr(pluggy.PluginManager, "subset_hook_caller", spy)
    monkeypatch.setenv("CLIMBOPT_PLUGINS", "tail,cot")
    reg = reg_mod.load_registry()
    assert reg.names("morphology") == ["tail"] and reg.names("objective") == ["cot"]
    assert ("climbopt_morphologies", ["tail"]) in calls
    assert ("climbopt_objectives", ["cot"]) in calls


FakeSeq = _seq_class("fake-file-seq")

GOOD_FILE = '''"""A single-file plugin."""
from climbopt import hookimpl
from climbopt.plugin.interfaces import PhaseDef, PhaseSequence


class Hop(PhaseSequence):
    name = "file-hop"

    def phases(self):
        return (PhaseDef("push", ("all",)), PhaseDef("flight", ()), PhaseDef("land", ("all",)))


@hookimpl
def climbopt_phase_sequences():
    return [Hop]
'''


@pytest.fixture
def plugin_dir(tmp_path, monkeypatch):
    """A folder of single-file plugins; the registry is reloaded after the test."""
    monkeypatch.delenv(reg_mod.DIR_VARIABLE, raising=False)
    (tmp_path / "hop.py").write_text(GOOD_FILE)
    yield tmp_path
    reg_mod.reset_registry()


def test_single_file_plugins_load_from_the_folder(plugin_dir, monkeypatch):
    (plugin_dir / "broken.py").write_text("import climbopt_no_such_module_abc\n")
    (plugin_dir / "misspelt.py").write_text(
        "from climbopt import hookimpl\n\n@hookimpl\ndef climbopt_morphology():\n    return []\n")
    (plugin_dir / "notes.txt").write_text("not a plugin")
    monkeypatch.setenv(reg_mod.DIR_VARIABLE, str(plugin_dir))
    monkeypatch.setenv("CLIMBOPT_PLUGINS", "tail")  # selects entry points; files always load
    reg = reg_mod.load_registry()
    assert reg.names("phases") == ["file-hop"] and reg.names("morphology") == ["tail"]
    info = reg.info("phases", "file-hop")
    assert info.entry_point == "hop" and info.package == str((plugin_dir / "hop.py").resolve())
    broken, misspelt = sorted(reg.problems)
    assert "'broken'" in broken and str(plugin_dir / "broken.py") in broken
    assert "failed to import" in broken and "climbopt_no_such_module_abc" in broken
    assert str(plugin_dir / "misspelt.py") in misspelt and "climbopt_morphology" in misspelt


def test_missing_plugin_folder_is_reported(tmp_path, monkeypatch):
    monkeypatch.setenv(reg_mod.DIR_VARIABLE, str(tmp_path / "nowhere"))
    monkeypatch.setenv("CLIMBOPT_PLUGINS", "tail")
    reg = reg_mod.load_registry()
    assert reg.names("morphology") == ["tail"]
    [msg] = reg.problems
    assert reg_mod.DIR_VARIABLE in msg and "nowhere" in msg


def test_cli_plugins_dir_option(plugin_dir, capsys):
    assert main(["--plugins-dir", str(plugin_dir), "plugins"]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if "file-hop" in ln)
    assert line.split()[0] == "phases" and str((plugin_dir / "hop.py").resolve()) in line
    assert main(["--plugins-dir", str(plugin_dir / "nowhere"), "plugins"]) == 2
    assert "--plugins-dir" in capsys.readouterr().err
