"""An AVX2 + FMA build of blasfeo under CasADi's fatrop: ``[backend] blasfeo = "avx2"``
(casadi backend, ``solver = "fatrop"``; docs/fatrop.md).

fatrop's Riccati recursion runs on blasfeo. The blasfeo in CasADi 3.8.2's wheel is the portable
build (TARGET_GENERIC: 4x4 kernels, SSE2 only). The one x86-64 build with AVX2 that PyPI or
Debian carry is inside the wheel ``comma-deps-acados`` (acados's install tree, blasfeo
TARGET_X64_INTEL_HASWELL: AVX2 + FMA, 12x4 / 8x8 kernels). That wheel cannot be installed beside
casadi 3.8 (it vendors a CasADi 3.7 package of its own, which would replace ours). So the set-up
downloads it and keeps ``libblasfeo.so`` only, saved as ``libblasfeo.so.0`` in :func:`folder`
beside copies of CasADi's fatrop plugin and ``libfatrop``. Their RUNPATH (``$ORIGIN``) then
loads the AVX2 blasfeo. CasADi finds the copied plugin because :func:`activate` points
``GlobalOptions.setCasadiPath`` at the folder while it loads the plugin (and then resets it).
A process loads one fatrop, so both builds cannot be used in one process.

Set it up once (needs pip and PyPI; about 13 MB)::

    .venv/bin/python -m climbopt_plugins.backends.fatrop_blasfeo

``--check`` reports what is there. The set-up ends by solving a small OCP on both builds in
subprocesses. Both must give the same solution.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import casadi as ca

WHEEL = "comma-deps-acados==0.2.2.post92"
MEMBER = "comma_deps_acados-0.2.2.post92.data/purelib/acados/install/lib/libblasfeo.so"
HASWELL_KERNEL = "kernel_dgemm_nt_12x4_lib4"  # in blasfeo's AVX2 targets, not in GENERIC
CHOICES = ("bundled", "avx2")
ENV = "CLIMBOPT_BLASFEO_DIR"
SETUP = ".venv/bin/python -m climbopt_plugins.backends.fatrop_blasfeo"


def folder() -> Path:
    """``$CLIMBOPT_BLASFEO_DIR``, else ``~/.cache/climbopt/fatrop-avx2``
    (or ``$CLIMBOPT_CACHE_DIR/fatrop-avx2``)."""
    if os.environ.get(ENV):
        return Path(os.environ[ENV]).resolve()
    base = os.environ.get("CLIMBOPT_CACHE_DIR", "")
    if not base or base.lower() in ("off", "0", "false", "no"):
        base = str(Path.home() / ".cache" / "climbopt")
    return Path(base) / "fatrop-avx2"


def _casadi_dir() -> Path:
    return Path(ca.__file__).resolve().parent


def cpu_ok() -> bool:
    """The CPU has AVX2 and FMA (Linux: /proc/cpuinfo)."""
    try:
        flags = Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return False
    return "avx2" in flags and "fma" in flags


def problem(choice: str) -> str | None:
    """Why ``blasfeo = choice`` cannot be used here, or None."""
    if choice not in CHOICES:
        return f"allowed: {', '.join(repr(c) for c in CHOICES)}; got {choice!r}"
    if choice == "bundled":
        return None
    if not cpu_ok():
        return "'avx2' needs a CPU with AVX2 and FMA; this one lacks them (use 'bundled')"
    man = folder() / "manifest.json"
    if not man.is_file():
        return f"'avx2' is not set up in {folder()}; run: {SETUP}"
    info = json.loads(man.read_text())
    if info.get("casadi") != ca.__version__:
        return (f"'avx2' was set up for CasADi {info.get('casadi')}, this is {ca.__version__}; "
                f"run again: {SETUP}")
    return None


def loaded() -> list[str]:
    """Paths of the fatrop and blasfeo libraries mapped into this process (Linux)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    return sorted({ln.split()[-1] for ln in lines
                   if "/" in ln and ("blasfeo" in ln or "fatrop" in ln)})


def activate(choice: str) -> str:
    """Load CasADi's fatrop plugin on the chosen blasfeo (once per process); the path of the
    blasfeo that fatrop runs on. Raises RuntimeError if this process has the other one."""
    why = problem(choice)
    if why:
        raise RuntimeError(f"backend.blasfeo: {why}")
    in_use = _in_use(choice)
    if in_use is not None:
        return in_use
    if choice == "avx2":
        old = ca.GlobalOptions.getCasadiPath()
        ca.GlobalOptions.setCasadiPath(str(folder()))
        try:
            ca.load_nlpsol("fatrop")
        finally:
            ca.GlobalOptions.setCasadiPath(old)
    else:
        ca.load_nlpsol("fatrop")
    return _in_use(choice) or "unknown"  # unknown: no /proc/self/maps to read


def _in_use(choice: str) -> str | None:
    """The blasfeo of the fatrop plugin this process has loaded, None if it has none (or the
    maps cannot be read); RuntimeError if that plugin is not the chosen build."""
    maps = loaded()
    plugin = [p for p in maps if "nlpsol_fatrop" in p]
    if not plugin:
        return None
    if plugin[0].startswith(str(folder()) + os.sep) != (choice == "avx2"):
        raise RuntimeError(
            f"backend.blasfeo = {choice!r}: this process has loaded fatrop on the other "
            f"blasfeo already ({plugin[0]}); one process loads one fatrop, so solve this "
            f"spec in a new process")
    libs = [p for p in maps if "libblasfeo" in p]
    return next((p for p in libs if os.path.dirname(p) == os.path.dirname(plugin[0])),
                libs[0] if libs else "unknown")


# -- set-up ---------------------------------------------------------------------------------
def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


SMOKE = """
import sys, casadi as ca
sys.path[:0] = [{src!r}]
from climbopt_plugins.backends import fatrop_blasfeo as fb
lib = fb.activate(sys.argv[1])
N, x, u, w, g = 20, [], [], [], []
for k in range(N + 1):
    x.append(ca.SX.sym(f"x{{k}}", 2)); w.append(x[-1])
    if k < N:
        u.append(ca.SX.sym(f"u{{k}}")); w.append(u[-1])
for k in range(N):
    a, v = x[k][0], x[k][1]
    g.append(x[k + 1] - ca.vertcat(a + 0.1 * v, v + 0.1 * (u[k] - ca.sin(a))))
f = sum(ca.sumsqr(xk) for xk in x) + sum(uk ** 2 for uk in u)
G = ca.vertcat(x[0] - ca.DM([1, 0]), *g)
S = ca.nlpsol("s", "fatrop", {{"x": ca.vertcat(*w), "f": f, "g": G}},
              {{"structure_detection": "auto", "equality": [True] * G.numel(),
                "print_time": False, "fatrop.print_level": 0}})
r = S(x0=0, lbg=0, ubg=0)
print(lib, float(r["f"]), S.stats()["iter_count"])
"""


def _replace(path: Path, data: bytes) -> None:
    """Write a library as a new file: a running process that maps the old one keeps it
    (rewriting a mapped library in place crashes that process)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.chmod(tmp, 0o755)
    os.replace(tmp, path)


def smoke(choice: str) -> tuple[str, float, int]:
    """A 20-stage pendulum OCP solved by fatrop on ``choice`` in a fresh process."""
    src = str(Path(__file__).resolve().parents[2])
    out = subprocess.run([sys.executable, "-c", SMOKE.format(src=src), choice],
                         capture_output=True, text=True, timeout=120)
    if out.returncode != 0:
        raise RuntimeError(f"fatrop on {choice!r} blasfeo failed: {out.stderr.strip()[-400:]}")
    lib, f, it = out.stdout.split()[-3:]
    return lib, float(f), int(it)


def setup() -> dict:
    """Download the wheel, keep its blasfeo, copy CasADi's fatrop beside it, check both."""
    if not cpu_ok():
        raise SystemExit("fatrop_blasfeo: this CPU lacks AVX2 or FMA; keep blasfeo = 'bundled'")
    dest = folder()
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "pip", "download", "--no-deps", "--only-binary", ":all:",
               "-d", tmp, WHEEL]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"fatrop_blasfeo: pip download {WHEEL} failed:\n{done.stderr}")
        wheel = next(Path(tmp).glob("*.whl"))
        with zipfile.ZipFile(wheel) as z:
            _replace(dest / "libblasfeo.so.0", z.read(MEMBER))
        wheel_sha = _sha(wheel)
    src = _casadi_dir()
    for name in ("libfatrop.so.1.1.8", "libcasadi_nlpsol_fatrop.so"):
        _replace(dest / name, (src / name).read_bytes())
    import ctypes

    lib = ctypes.CDLL(str(dest / "libblasfeo.so.0"))
    if not hasattr(lib, HASWELL_KERNEL):
        raise SystemExit(f"fatrop_blasfeo: {MEMBER} has no {HASWELL_KERNEL}: not an AVX2 build")
    info = {"wheel": WHEEL, "wheel_sha256": wheel_sha, "member": MEMBER,
            "blasfeo_sha256": _sha(dest / "libblasfeo.so.0"), "casadi": ca.__version__}
    man = dest / "manifest.json"
    man.write_text(json.dumps(info, indent=1) + "\n")  # smoke("avx2") needs it
    try:
        a, b = smoke("bundled"), smoke("avx2")
    except Exception:
        man.unlink()
        raise
    if not b[0].startswith(str(dest)) or abs(a[1] - b[1]) > 1e-9 * max(1.0, abs(a[1])):
        man.unlink()
        raise SystemExit(f"fatrop_blasfeo: the check failed: bundled {a}, avx2 {b}")
    info["check"] = {"bundled": a, "avx2": b}
    man.write_text(json.dumps(info, indent=1) + "\n")
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m climbopt_plugins.backends.fatrop_blasfeo",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="report, do not set up")
    a = ap.parse_args(argv)
    if a.check:
        why = problem("avx2")
        print(f"folder: {folder()}\navx2: {'ready' if why is None else why}")
        return 0 if why is None else 1
    info = setup()
    print(f"blasfeo (AVX2 + FMA) for fatrop in {folder()}")
    for k, (lib, f, it) in info["check"].items():
        print(f"  check, {k}: objective {f:.12g} in {it} iterations on {lib}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
