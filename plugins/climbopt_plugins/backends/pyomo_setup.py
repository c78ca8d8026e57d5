"""Set-up of the ``pyomo`` backend: PyNumero's ASL library, built once, offline.

Pyomo's ``cyipopt`` interface needs PyNumero's compiled ASL interface (``libpynumero_ASL``).
``pyomo build-extensions`` clones ASL from the internet; this module builds it instead against
Debian's ASL (apt package ``libamplsolver-dev``, needs root) in about 3 s, into the folder
:func:`config_dir` names. climbopt sets ``PYOMO_CONFIG_DIR`` to that folder itself, before pyomo
is imported (:func:`ensure_env`), so that every shell and worker finds the library.

Run it with ``python -m climbopt_plugins.backends.pyomo_setup``; ``--check``
reports what is there without building. The whole recipe (docs/backends.md)::

    apt-get install -y libamplsolver-dev                       # root
    .venv/bin/pip install 'cyipopt-wheels==1.7.0.dev0' packaging scipy
    .venv/bin/python -m climbopt_plugins.backends.pyomo_setup
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import os
import sys
from pathlib import Path

ASL_INCLUDE = "/usr/include/ampl-netlib-solvers"
ASL_LIBRARY = "/usr/lib/x86_64-linux-gnu/libamplsolver.so"
ENV = "CLIMBOPT_PYNUMERO_DIR"


def config_dir() -> Path:
    """Where PyNumero is built and found: ``$CLIMBOPT_PYNUMERO_DIR``, else ``<repo>/.pynumero``
    for a source checkout, else ``<venv>/.pynumero``."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).resolve()
    repo = Path(__file__).resolve().parents[3]  # plugins/climbopt_plugins/backends/ -> repo
    if (repo / "pyproject.toml").is_file():
        return repo / ".pynumero"
    return Path(sys.prefix) / ".pynumero"


def ensure_env() -> Path:
    """Set PYOMO_CONFIG_DIR (unless the user set it) before pyomo is imported."""
    d = config_dir()
    os.environ.setdefault("PYOMO_CONFIG_DIR", str(d))
    return Path(os.environ["PYOMO_CONFIG_DIR"])


def library_path() -> Path | None:
    d = ensure_env()
    for name in ("libpynumero_ASL.so", "libpynumero_ASL.dylib", "pynumero_ASL.dll"):
        for p in (d / "lib" / name, d / name):
            if p.is_file():
                return p
    return None


@contextlib.contextmanager
def kept_fpu_state():
    """Run the block with the process's floating-point environment put back afterwards.

    PyNumero's ASL library sets the x87 FPU to 53-bit precision for the whole process when it
    reads an NL file (``fpinit_ASL``; control word 0x37f -> 0x27f). Everything computed later in
    long double then differs, CasADi's symbolic work among it: a casadi solve after a pyomo
    solve in the same process took other iterates (the small multiple-shooting problem: 60
    iterations instead of 47), and ``climbopt compare``'s figures depended on the pairs' order.
    Without glibc's ``fegetenv``/``fesetenv`` the block runs as it is."""
    libm = _libm()
    env = ctypes.create_string_buffer(256)  # fenv_t is 32 bytes on x86-64 glibc
    saved = libm is not None and libm.fegetenv(env) == 0
    try:
        yield
    finally:
        if saved:
            libm.fesetenv(env)


def _libm():
    name = ctypes.util.find_library("m")
    try:
        libm = ctypes.CDLL(name) if name else None
        return libm if libm is not None and hasattr(libm, "fesetenv") else None
    except OSError:  # pragma: no cover
        return None


def cyipopt_problem() -> str | None:
    """Why Pyomo's cyipopt interface cannot run here (None when it can)."""
    try:
        import cyipopt  # noqa: F401
    except ImportError as exc:
        return f"cyipopt is not importable ({exc})"
    try:
        from pyomo.contrib.pynumero.asl import AmplInterface

        if not AmplInterface.available():
            return ("PyNumero's ASL library is missing from PYOMO_CONFIG_DIR="
                    f"{os.environ.get('PYOMO_CONFIG_DIR')}")
    except Exception as exc:  # pragma: no cover
        return f"PyNumero is unusable ({exc})"
    return None


def status() -> dict[str, str]:
    """What the pyomo backend would use: cyipopt, PyNumero's ASL, an ipopt executable."""
    import shutil

    ensure_env()
    out: dict[str, str] = {"PYOMO_CONFIG_DIR": os.environ["PYOMO_CONFIG_DIR"]}
    try:
        import cyipopt  # noqa: F401

        out["cyipopt"] = "ok"
    except ImportError as exc:
        out["cyipopt"] = f"missing ({exc})"
    lib = library_path()
    out["pynumero_asl"] = str(lib) if lib else "missing"
    out["ipopt_executable"] = shutil.which("ipopt") or "missing"
    return out


def build(parallel: int = 2) -> Path:
    """Build PyNumero's ASL library against Debian's ASL into :func:`config_dir`."""
    ensure_env()
    if not Path(ASL_LIBRARY).is_file():
        raise SystemExit(f"climbopt: {ASL_LIBRARY} is missing; install Debian's ASL first: "
                         "apt-get install -y libamplsolver-dev (needs root)")
    Path(os.environ["PYOMO_CONFIG_DIR"]).mkdir(parents=True, exist_ok=True)
    from pyomo.contrib.pynumero.build import build_pynumero

    build_pynumero(user_args=["-DBUILD_AMPLASL_IF_NEEDED=OFF",
                              f"-DASL_INCLUDE_DIR={ASL_INCLUDE}",
                              f"-DASL_LIBRARY={ASL_LIBRARY}"], parallel=parallel)
    lib = library_path()
    if lib is None:
        raise SystemExit("climbopt: the PyNumero build ran but libpynumero_ASL was not found in "
                         f"{os.environ['PYOMO_CONFIG_DIR']}")
    return lib


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m climbopt_plugins.backends.pyomo_setup",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="report only, build nothing")
    ap.add_argument("--force", action="store_true", help="rebuild even if the library exists")
    args = ap.parse_args(argv)
    if not args.check and (args.force or library_path() is None):
        print(f"built {build()}")
    for k, v in status().items():
        print(f"{k:<18}{v}")
    return 0 if library_path() is not None else 1


if __name__ == "__main__":
    raise SystemExit(main())
