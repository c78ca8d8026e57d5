"""The plugin manager: loads plugins and looks them up by name.

Two routes, both through pluggy (hook implementations validated by ``pm.register`` and
``pm.check_pending``, hooks called through pluggy's hook callers):

- the ``climbopt`` entry-point group of installed packages; ``CLIMBOPT_PLUGINS``
  (comma-separated entry-point names, or ``all``, the default) chooses which load;
- single files: every ``*.py`` in the folders of ``CLIMBOPT_PLUGINS_DIR`` (one folder, or
  several separated by ``os.pathsep``; the CLI's ``climbopt --plugins-dir DIR`` sets it), each
  loaded as a plugin module named after its file, without installing anything. These always load
  (``CLIMBOPT_PLUGINS`` selects entry points only).

A plugin that fails to import, implements a hook no specification declares (a misspelt
``climbopt_morphology``), defines a ``climbopt_*`` function without ``@climbopt.hookimpl`` or
with a wrong signature is reported (``registry().problems``, naming the plugin and its package
or file) and skipped; a hook that raises is reported and the plugin's other hooks still load; a
name already taken is reported and skipped. The others still load. climbopt's own plugins load
first, so a third-party plugin cannot shadow a built-in.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from types import ModuleType

import pluggy

from climbopt.errors import SpecError
from climbopt.plugin import hookspecs

GROUP = "climbopt"
DIR_VARIABLE = "CLIMBOPT_PLUGINS_DIR"
_MARKER = f"{GROUP}_impl"  # the attribute pluggy's HookimplMarker sets on a hook implementation


@dataclass(frozen=True)
class PluginInfo:
    kind: str
    name: str
    cls: type
    entry_point: str
    package: str  # the distribution's name, or the file's path for a single-file plugin
    version: str
    origin: str = ""  # "package 'x'" or "file '/path/x.py'" (for messages)


@dataclass
class Registry:
    plugins: dict[str, dict[str, PluginInfo]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def get(self, kind: str, name: str) -> type:
        """The plugin class of ``kind`` called ``name``; a SpecError lists the registered names."""
        table = self.plugins.get(kind, {})
        if name not in table:
            known = ", ".join(sorted(table)) or "(none)"
            raise SpecError(f"{kind}.name", f"unknown {kind} plugin {name!r}; registered: {known}")
        return table[name].cls

    def names(self, kind: str) -> list[str]:
        return sorted(self.plugins.get(kind, {}))

    def info(self, kind: str, name: str) -> PluginInfo:
        return self.plugins[kind][name]


@dataclass(frozen=True)
class _Source:
    """One plugin module and where it came from (for PluginInfo and problem messages)."""

    name: str  # entry-point name, or the file's stem
    package: str
    version: str
    origin: str  # "package 'x'" or "file '/path/x.py'"
    module: object


def _selected() -> set[str] | None:
    raw = os.environ.get("CLIMBOPT_PLUGINS", "all").strip()
    if raw in ("", "all"):
        return None
    return {s.strip() for s in raw.split(",") if s.strip()}


def _load_order(ep) -> tuple[bool, str, str]:
    pkg = getattr(getattr(ep, "dist", None), "name", None) or ""
    return (pkg != "climbopt", pkg, ep.name)


def plugin_dirs() -> list[Path]:
    """The folders of ``CLIMBOPT_PLUGINS_DIR`` (empty when unset)."""
    raw = os.environ.get(DIR_VARIABLE, "").strip()
    return [Path(s) for s in raw.split(os.pathsep) if s.strip()]


def load_file(path: Path) -> ModuleType:
    """Import one ``.py`` file as a module (once per path and process)."""
    path = path.resolve()
    stem = "".join(c if c.isalnum() else "_" for c in path.stem)
    tag = hashlib.sha1(str(path).encode()).hexdigest()[:8]
    modname = f"climbopt_plugin_file_{stem}_{tag}"
    if modname in sys.modules:
        return sys.modules[modname]
    spec = importlib.util.spec_from_file_location(modname, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"cannot load {str(path)!r} as a module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[modname]
        raise
    return module


def _entry_point_sources(reg: Registry) -> list[_Source]:
    chosen = _selected()
    out = []
    # climbopt's own plugins first, so that a duplicate name is reported against the newcomer
    # (whatever its name sorts as); then by package and entry-point name
    for ep in sorted(entry_points(group=GROUP), key=_load_order):
        if chosen is not None and ep.name not in chosen:
            continue
        dist = getattr(ep, "dist", None)
        pkg = dist.name if dist is not None else "?"
        ver = dist.version if dist is not None else "?"
        try:
            module = ep.load()
        except Exception as exc:  # a broken plugin must not take the others down
            reg.problems.append(f"plugin {ep.name!r} from package {pkg!r} failed to import: "
                                f"{type(exc).__name__}: {exc}")
            continue
        out.append(_Source(ep.name, pkg, ver, f"package {pkg!r}", module))
    return out


def _file_sources(reg: Registry) -> list[_Source]:
    out = []
    for folder in plugin_dirs():
        if not folder.is_dir():
            reg.problems.append(f"{DIR_VARIABLE}: no folder at {str(folder)!r}")
            continue
        for path in sorted(folder.glob("*.py")):
            origin = f"file {str(path.resolve())!r}"
            try:
                module = load_file(path)
            except Exception as exc:
                reg.problems.append(f"plugin {path.stem!r} from {origin} failed to import: "
                                    f"{type(exc).__name__}: {exc}")
                continue
            out.append(_Source(path.stem, str(path.resolve()), "-", origin, module))
    return out


def _unmarked(module: object) -> list[str]:
    """``climbopt_*`` functions of a module that pluggy would silently ignore (no marker)."""
    names = []
    for attr in sorted(vars(module) if hasattr(module, "__dict__") else ()):
        obj = getattr(module, attr, None)
        if attr.startswith(f"{GROUP}_") and callable(obj) and not hasattr(obj, _MARKER):
            names.append(attr)
    return names


def _register(pm: pluggy.PluginManager, src: _Source, reg: Registry) -> bool:
    """Register one plugin module with pluggy's validation; report and skip it on a problem."""
    who = f"plugin {src.name!r} from {src.origin}"
    hooks = ", ".join(hookspecs.KINDS.values())
    bare = _unmarked(src.module)
    if bare:
        reg.problems.append(f"{who}: {', '.join(bare)} lacks the @climbopt.hookimpl marker "
                            f"(hooks: {hooks}); plugin skipped")
        return False
    try:
        pm.register(src.module, name=f"{src.name}:{id(src.module)}")
    except Exception as exc:  # pluggy.PluginValidationError: a wrong signature; or a repeat
        reg.problems.append(f"{who}: {type(exc).__name__}: {exc}; plugin skipped")
        return False
    try:
        pm.check_pending()  # a hook implementation without a specification (a misspelt name)
    except pluggy.PluginValidationError:
        unknown = [c.name for c in (pm.get_hookcallers(src.module) or ()) if not c.has_spec()]
        pm.unregister(src.module)
        reg.problems.append(f"{who}: unknown hook {', '.join(unknown)} (hooks: {hooks}); "
                            "plugin skipped")
        return False
    return True


def _collect(pm: pluggy.PluginManager, src: _Source, others: list[object],
             reg: Registry) -> None:
    """Call each hook of one plugin through pluggy (a subset caller without the other plugins)
    and register the classes it returns."""
    who = f"plugin {src.name!r} from {src.origin}"
    for kind, hook in hookspecs.KINDS.items():
        caller = pm.subset_hook_caller(hook, remove_plugins=others)
        if not caller.get_hookimpls():
            continue
        try:
            results = caller()
        except Exception as exc:
            reg.problems.append(f"{who}: {hook}() raised {type(exc).__name__}: {exc}")
            continue
        for classes in results:
            for cls in classes or []:
                name = getattr(cls, "name", None)
                if not isinstance(name, str) or not name:
                    reg.problems.append(f"{who}: {cls!r} has no name")
                    continue
                if name in reg.plugins[kind]:
                    other = reg.plugins[kind][name]
                    reg.problems.append(
                        f"{who}: {kind} name {name!r} is already registered by "
                        f"{other.entry_point!r} from {other.origin}; skipped")
                    continue
                reg.plugins[kind][name] = PluginInfo(kind, name, cls, src.name, src.package,
                                                     src.version, src.origin)


def load_registry(extra_modules: tuple[object, ...] = ()) -> Registry:
    """Discover entry points, plugin files and any extra hook modules (for tests) into a fresh
    Registry."""
    pm = pluggy.PluginManager(GROUP)
    pm.add_hookspecs(hookspecs)
    reg = Registry(plugins={k: {} for k in hookspecs.KINDS})
    sources = _entry_point_sources(reg) + _file_sources(reg)
    for module in extra_modules:
        if isinstance(module, str):
            module = importlib.import_module(module)
        name = getattr(module, "__name__", "extra")
        sources.append(_Source(name, "(in-process)", "-", "package '(in-process)'", module))
    loaded = [s for s in sources if _register(pm, s, reg)]
    for src in loaded:
        _collect(pm, src, [s.module for s in loaded if s.module is not src.module], reg)
    return reg


_REGISTRY: Registry | None = None


def registry() -> Registry:
    """The process-wide registry (loaded on first use)."""
    global _REGISTRY
    if _REGISTRY is None:
        _REGISTRY = load_registry()
    return _REGISTRY


def reset_registry() -> None:
    global _REGISTRY
    _REGISTRY = None
