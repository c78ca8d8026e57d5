"""climbopt: trajectory optimisation of tail-supported climbing.

Public API::

    climbopt.morphology(name, **param_overrides) -> Model
    climbopt.plugins() -> {kind: [names]}
    climbopt.load_spec(path, overrides=()) -> Spec
    climbopt.run(spec, out=None) -> (Solution, run folder)
    climbopt.Solution.load(folder)
"""

from __future__ import annotations

from climbopt.plugin.hookspecs import hookimpl

__version__ = "0.1.0"

__all__ = ["hookimpl", "morphology", "plugins", "load_spec", "run", "Solution", "__version__"]


def morphology(name: str, **param_overrides: float):
    """The registered morphology ``name`` with its parameters (SI) overridden."""
    from climbopt.mechanics.model import Model
    from climbopt.plugin.registry import registry

    cls = registry().get("morphology", name)
    return Model(cls(), param_overrides)


def plugins() -> dict[str, list[str]]:
    """Registered plugin names by kind."""
    from climbopt.plugin.registry import registry

    reg = registry()
    return {kind: reg.names(kind) for kind in reg.plugins}


def load_spec(path, overrides=()):
    from climbopt.problem.resolve import load_spec as _load

    return _load(path, overrides)


def run(spec, out=None, **kw):
    from climbopt.runs.runner import run as _run

    return _run(spec, out=out, **kw)


def __getattr__(name):
    if name == "Solution":
        from climbopt.runs.solution import Solution

        return Solution
    raise AttributeError(name)
