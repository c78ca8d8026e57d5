"""Compiled block derivatives for the casadi backend: C code from CasADi's code generator, built
by the system C compiler once per block algorithm and kept in the disk cache.

Every group of repeated blocks (:mod:`.blocks`) with at least two members is one file set in
``<cache>/codegen/`` (``$CLIMBOPT_CACHE_DIR``, default ``~/.cache/climbopt``): ``<id>.so`` with
the block's g, Jacobian and Hessian functions and ``<id>.json`` with their sparsity. ``<id>``
hashes the block's serialised algorithm, the CasADi version and the compiler flags, so every
structure, process and sweep point that has the block shares the file. Singleton blocks (the
impact, lift-off and end pose, whose constants change with the jump height) are not compiled.

Modes (backend option ``codegen``, or ``$CLIMBOPT_CODEGEN`` which overrides it):

- ``background`` (default): use what is compiled; for a block not compiled yet, solve with
  CasADi's SX virtual machine now and start the compiler in a detached process, so that the
  next run or sweep point finds the library. Nobody waits for the compiler.
- ``wait``: compile what is missing before solving (about 5-10 s per block algorithm, once).
- ``off``: never compile; SX virtual machine only.

Compiled and virtual-machine evaluations run the same algorithm in the same order (plain -O1,
no fast-math), so results agree to rounding; the tests compare them.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import casadi as ca

from climbopt.errors import SpecError
from climbopt.mechanics.cache import cache_dir

from .blocks import Group, derive, resolve

MODES = ("background", "wait", "off")
FLAGS = ("-O1", "-fPIC", "-shared")
LOCK_SECONDS = 600.0  # a compile lock older than this is taken to be abandoned


def mode(option: str) -> str:
    """The effective mode: ``$CLIMBOPT_CODEGEN`` if set, else the backend option; a bad value
    is a SpecError naming where it came from."""
    env = os.environ.get("CLIMBOPT_CODEGEN", "").strip().lower()
    m = env or option
    if m not in MODES:
        raise SpecError("$CLIMBOPT_CODEGEN" if env else "backend.codegen",
                        f"{m!r} is not a codegen mode; allowed: {', '.join(MODES)}")
    return m


def compiler() -> str | None:
    cc = os.environ.get("CC") or "gcc"
    return shutil.which(cc)


def _folder() -> Path | None:
    d = cache_dir()
    return None if d is None else d / "codegen"


def _id(key: str) -> str:
    text = "|".join([key, ca.__version__, " ".join(FLAGS)])
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def _sp_json(sp: ca.Sparsity) -> dict:
    return {"shape": [sp.size1(), sp.size2()], "colind": list(sp.colind()),
            "row": list(sp.row())}


def _sp(d: dict) -> ca.Sparsity:
    return ca.Sparsity(d["shape"][0], d["shape"][1], d["colind"], d["row"])


def _load(folder: Path, gr: Group) -> Group | None:
    so, meta = folder / f"{_id(gr.key)}.so", folder / f"{_id(gr.key)}.json"
    if not (so.exists() and meta.exists()):
        return None
    try:
        info = json.loads(meta.read_text())
        name = info["name"]
        f, jf, hf = (ca.external(f"{p}_{name}", str(so)) for p in "gjh")
        return Group(gr.key, f, jf, hf, _sp(info["jac"]), _sp(info["hess"]), gr.cols, gr.rows)
    except (OSError, RuntimeError, ValueError, KeyError):
        return None  # a damaged file: fall back to the virtual machine


def _sources(folder: Path, gr: Group, derived: tuple) -> tuple[Path, Path, Path]:
    """Write the C file and the sparsity sidecar; return (c file, .so target, lock)."""
    fid = _id(gr.key)
    f, jf, hf, js, hs = derived
    folder.mkdir(parents=True, exist_ok=True)
    meta = folder / f"{fid}.json"
    tmp = folder / f".{fid}.{os.getpid()}.json"
    tmp.write_text(json.dumps({"name": gr.key[:16], "jac": _sp_json(js),
                               "hess": _sp_json(hs)}))
    os.replace(tmp, meta)
    cg = ca.CodeGenerator(f"climbopt_{fid}_{os.getpid()}.c", {"with_header": False})
    for fn in (f, jf, hf):
        cg.add(fn)
    cfile = Path(cg.generate(str(folder) + os.sep))
    return cfile, folder / f"{fid}.so", folder / f"{fid}.lock"


def _take_lock(lock: Path) -> bool:
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        os.close(fd)
        return True
    except FileExistsError:
        try:
            if time.time() - lock.stat().st_mtime > LOCK_SECONDS:
                lock.unlink(missing_ok=True)
                return _take_lock(lock)
        except OSError:
            pass
        return False


def _command(cc: str, cfile: Path, so: Path) -> list[str]:
    """One compile job as an argument list (no shell: the cache path may hold any character):
    compile to a temporary name, rename onto ``so``, remove the C file and the lock."""
    tmp = so.with_name(f".{so.stem}.{os.getpid()}.so")
    return [cc, *FLAGS, str(cfile), "-o", str(tmp), "-lm", str(so), str(cfile),
            str(so.with_suffix(".lock"))]


#: runs compile jobs given as JSON in argv[1]; no file name is ever parsed by a shell
_JOB_SCRIPT = """
import json, os, subprocess, sys
for job in json.loads(sys.argv[1]):
    argv, (so, cfile, lock) = job[:-3], job[-3:]
    tmp = argv[argv.index("-o") + 1]
    try:
        if subprocess.run(argv, check=False, capture_output=True).returncode == 0:
            os.replace(tmp, so)
    except OSError:
        pass
    for f in (cfile, tmp, lock):
        try:
            os.unlink(f)
        except OSError:
            pass
"""


def _run_jobs(jobs: list[list[str]], background: bool) -> None:
    import sys

    argv = [sys.executable, "-c", _JOB_SCRIPT, json.dumps(jobs)]
    if not background:
        subprocess.run(argv, check=False, capture_output=True)
        return
    nice = shutil.which("nice")  # one detached, low-priority job: the solve keeps its core
    subprocess.Popen(([nice, "-n", "19"] if nice else []) + argv, start_new_session=True,
                     stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL)


def lower(gs: list[Group], option: str = "background") -> tuple[list[Group], dict]:
    """Groups with derivatives: compiled from the cache where present (and, by mode, compiled
    now or in the background where not), derived for the SX virtual machine otherwise.
    Returns the groups and a summary for the solver statistics."""
    m = mode(option)
    folder, cc = _folder(), compiler()
    out, info = [], {"codegen": m, "blocks_compiled": 0, "blocks_vm": 0, "compiling": 0}
    background: list[list[str]] = []
    for gr in gs:
        if m == "off" or folder is None or gr.members < 2:
            out.extend(resolve([gr]))
            info["blocks_vm"] += 1
            continue
        hit = _load(folder, gr)
        if hit is None and cc is not None:
            derived = derive(gr.fn, gr.key)
            lock = folder / f"{_id(gr.key)}.lock"
            folder.mkdir(parents=True, exist_ok=True)
            if _take_lock(lock):
                try:
                    cfile, so, lock = _sources(folder, gr, derived)
                except Exception:
                    lock.unlink(missing_ok=True)
                    raise
                cmd = _command(cc, cfile, so)
                if m == "wait":
                    _run_jobs([cmd], background=False)
                    hit = _load(folder, gr)
                else:
                    background.append(cmd)
                    info["compiling"] += 1
            elif m == "wait":  # another process compiles it: wait for its result
                t0 = time.time()
                while lock.exists() and time.time() - t0 < LOCK_SECONDS:
                    time.sleep(0.2)
                hit = _load(folder, gr)
        if hit is not None:
            out.append(hit)
            info["blocks_compiled"] += 1
        else:
            out.extend(resolve([gr]))
            info["blocks_vm"] += 1
    if background:
        _run_jobs(background, background=True)
    return out, info

