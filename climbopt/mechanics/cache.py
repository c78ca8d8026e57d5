"""The on-disk cache of derived expressions (climbopt.mechanics.derive).

The derived expressions (T, V, total mass, M, f_cg, J, Jdot qd; eq. A.1-A.8, 8-9) are stored as
one serialised CasADi Function of (q, qd, p), keyed by a hash of the morphology's declaration,
its options, the climbopt version and the CasADi version, in ``$CLIMBOPT_CACHE_DIR`` (default
``~/.cache/climbopt``; ``off`` disables it). A hit rebuilds the same attributes by calling the
loaded Function on fresh symbols.

The functions take the symbolic model duck-typed (attributes ``name``, ``declaration_key``,
``q``, ``qd``, ``p`` and the names of ``DERIVED``) so that this module imports nothing of
``derive``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import casadi as ca

#: The attributes of a SymbolicModel the disk cache holds.
DERIVED = ("T", "V", "total_mass", "M", "f_cg", "J", "Jdqd")


def cache_dir() -> Path | None:
    """The disk cache folder (``$CLIMBOPT_CACHE_DIR``, default ``~/.cache/climbopt``), or None
    when the variable is ``off``."""
    v = os.environ.get("CLIMBOPT_CACHE_DIR", "")
    if v.lower() in ("off", "0", "false", "no"):
        return None
    return Path(v) if v else Path.home() / ".cache" / "climbopt"


def declaration_key(morph: Any, coordinates: tuple[str, ...], decl: Any,
                    pose_names: tuple[str, ...] = ()) -> str:
    """A hash of what ``morph`` declares: its name, class, options, coordinates, parameter
    names (and pose parameter names) and declaration (symbolic in the parameters, with the
    damping it is derived with), the climbopt and CasADi versions."""
    from climbopt import __version__

    text = "|".join([morph.name, type(morph).__module__, type(morph).__qualname__,
                     repr(getattr(morph, "options", None)), str(tuple(coordinates)),
                     str(tuple(morph.params)), str(tuple(pose_names)), repr(decl),
                     __version__, ca.__version__])
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def cache_file(sm: Any) -> Path | None:
    """The cache file of a symbolic model, or None when the cache is off."""
    d = cache_dir()
    return None if d is None else d / f"model-{sm.name}-{sm.declaration_key}.casadi"


def load(sm: Any) -> dict[str, Any] | None:
    """The derived expressions of ``sm`` in its own symbols, or None on a miss."""
    f = cache_file(sm)
    if f is None or not f.is_file():
        return None
    try:
        fn = ca.Function.deserialize(f.read_text())
        out = fn(sm.q, sm.qd, sm.p)
    except Exception:  # a corrupt or foreign file: derive again (and overwrite it)
        return None
    return dict(zip(DERIVED, out))


def store(sm: Any) -> None:
    """Write the derived expressions of ``sm`` (atomically; a read-only folder is ignored)."""
    f = cache_file(sm)
    if f is None:
        return
    try:
        fn = ca.Function("derived", [sm.q, sm.qd, sm.p], [getattr(sm, k) for k in DERIVED],
                         ["q", "qd", "p"], list(DERIVED))
        f.parent.mkdir(parents=True, exist_ok=True)
        tmp = f.with_name(f"{f.name}.{os.getpid()}.tmp")
        tmp.write_text(fn.serialize())
        os.replace(tmp, f)
    except OSError:  # a read-only cache folder only costs the next process a derivation
        pass
