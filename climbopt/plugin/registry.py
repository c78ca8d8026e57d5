"""The plugin manager: loads the ``climbopt`` entry points and looks plugins up by name.

``CLIMBOPT_PLUGINS`` (comma-separated entry-point names, or ``all``, the default) chooses which
installed plugins load. A plugin that fails to import, or registers a name already taken, is
reported (``registry().problems``, naming the plugin and its package) and skipped; the others
still load. climbopt's own plugins load first, so a third-party plugin cannot shadow a built-in.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass, field
from importlib.metadata import entry_points

import pluggy

from climbopt.errors import SpecError
from climbopt.plugin import hookspecs

GROUP = "climbopt"


@dataclass(frozen=True)
class PluginInfo:
    kind: str
    name: str
    cls: type
    entry_point: str
    package: str
    version: str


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


def _selected() -> set[str] | None:
    raw = os.environ.get("CLIMBOPT_PLUGINS", "all").strip()
    if raw in ("", "all"):
        return None
    return {s.strip() for s in raw.split(",") if s.strip()}


def _load_order(ep) -> tuple[bool, str, str]:
    pkg = getattr(getattr(ep, "dist", None), "name", None) or ""
    return (pkg != "climbopt", pkg, ep.name)


def load_registry(extra_modules: tuple[object, ...] = ()) -> Registry:
    """Discover entry points (and any extra hook modules, for tests) into a fresh Registry."""
    pm = pluggy.PluginManager("climbopt")
    pm.add_hookspecs(hookspecs)
    reg = Registry(plugins={k: {} for k in hookspecs.KINDS})
    chosen = _selected()
    sources: list[tuple[str, str, str, object]] = []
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
            reg.problems.append(
                f"plugin {ep.name!r} from package {pkg!r} failed to import: "
                f"{type(exc).__name__}: {exc}")
            continue
        sources.append((ep.name, pkg, ver, module))
    for module in extra_modules:
        if isinstance(module, str):
            module = importlib.import_module(module)
        sources.append((getattr(module, "__name__", "extra"), "(in-process)", "-", module))
    for ep_name, pkg, ver, module in sources:
        pm.register(module, name=f"{ep_name}:{id(module)}")
        for kind, hook in hookspecs.KINDS.items():
            impl = getattr(module, hook, None)
            if impl is None:
                continue
            try:
                classes = impl() or []
            except Exception as exc:
                reg.problems.append(f"plugin {ep_name!r} from package {pkg!r}: {hook}() raised "
                                    f"{type(exc).__name__}: {exc}")
                continue
            for cls in classes:
                name = getattr(cls, "name", None)
                if not isinstance(name, str) or not name:
                    reg.problems.append(f"plugin {ep_name!r} from package {pkg!r}: {cls!r} has "
                                        "no name")
                    continue
                if name in reg.plugins[kind]:
                    other = reg.plugins[kind][name]
                    reg.problems.append(
                        f"plugin {ep_name!r} from package {pkg!r}: {kind} name {name!r} is "
                        f"already registered by {other.entry_point!r} from package "
                        f"{other.package!r}; skipped")
                    continue
                reg.plugins[kind][name] = PluginInfo(kind, name, cls, ep_name, pkg, ver)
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
