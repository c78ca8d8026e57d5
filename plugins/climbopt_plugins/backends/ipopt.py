"""IPOPT settings shared by the backends that drive IPOPT (casadi, pyomo).

``DEFAULTS``: the options every IPOPT solve starts from (a spec's ``[backend.options]`` and the
runner's options override them). ``mumps_pivot_order = 2`` (AMF) instead of MUMPS's automatic
choice: on the nominal problem the same optimum in the same 46 iterations (0.37 s against
0.43 s); at 80 segments per phase 131 iterations and 17.3 s against 250 and 60.8 s; on a
16-point jump-height chain the same CoT at every point (docs/speed.md).
``mumps_mem_percent = 100`` instead of IPOPT's 1000: MUMPS's work space is allocated afresh
for every factorisation, and ten times the estimate cost page faults (system time) on every
one; with 100 the same iterates and optimum, and solves 21-24 % faster at 20 and 40 segments
per phase (1.64 -> 1.30 s, 4.94 -> 3.76 s; medians of 3), 11 % at 80, none at 10. Should MUMPS
run short, IPOPT raises the percentage and factorises again.

``WARM_START``: what a warm start (primal point and multipliers, ``warm_start_init_point``) sets
unless the spec's ``[backend.options]`` says otherwise. A warm start usually comes from a
neighbouring problem (continuation along a sweep), not from the same optimum, so the barrier
starts moderate and the point is pushed off its bounds. Measured on a 16-point jump-height chain
(dy 40 -> 66 mm, dt = 0.14 s; cold starts 873 iterations in all): mu_init 1e-6 with pushes of
1e-9 took 2632 iterations; 1e-4 / 1e-6, 474; 1e-5 / 1e-6, 416; 1e-3 / 1e-6, 647;
1e-4 / 1e-4, 359; 1e-4 / 1e-3, 352 (kept).
"""

from __future__ import annotations

DEFAULTS = {"max_iter": 2000, "tol": 1e-8, "acceptable_tol": 1e-6, "print_level": 5,
            "mumps_pivot_order": 2, "mumps_mem_percent": 100}

WARM_START = {"mu_init": 1e-4, "warm_start_bound_push": 1e-3,
              "warm_start_mult_bound_push": 1e-3}

#: A start from the primal point of the same problem at a coarser state resolution (no
#: multipliers): at dy = 40 mm, dt = 0.14 s, 10 torque pieces, 4 collocation intervals per piece
#: started this way from the 2-interval optimum converged in 85 iterations (cold: failed after
#: 277); docs/accuracy.md.
NEARBY_START = {"mu_init": 1e-4, "warm_start_init_point": "yes", "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6}

_IPOPT = {
    "Solve_Succeeded": ("optimal", False),
    "Solved_To_Acceptable_Level": ("optimal", True),
    "Infeasible_Problem_Detected": ("infeasible", False),
    "Restoration_Failed": ("infeasible", False),
    "Not_Enough_Degrees_Of_Freedom": ("infeasible", False),
    "Maximum_Iterations_Exceeded": ("max_iterations", False),
    "Maximum_CpuTime_Exceeded": ("max_iterations", False),
    "Maximum_WallTime_Exceeded": ("max_iterations", False),
}


def from_ipopt(return_status: str) -> tuple[str, bool]:
    """(status, acceptable) of an IPOPT return status; anything unknown is ``failed``."""
    return _IPOPT.get(return_status, ("failed", False))


# -- IPOPT's own option list: what a spec's [backend.options] may hold ------------------------
#: options IPOPT takes but does not document
UNDOCUMENTED = {"sb": {"type": "string", "values": ["yes", "no"]}}

_PROBE = r"""
import casadi as ca
x = ca.SX.sym("x")
s = ca.nlpsol("probe", "ipopt", {"x": x, "f": x ** 2}, {
    "print_time": False, "ipopt.print_options_documentation": "yes",
    "ipopt.print_options_mode": "doxygen", "ipopt.print_advanced_options": "yes",
    "ipopt.max_iter": 0, "ipopt.print_level": 5})
s.print_options()
s(x0=1)
"""
_OPTIONS: dict[str, dict] = {}
_NLPSOL: dict[str, str] = {}


def _parse(doc: str) -> dict[str, dict]:
    """IPOPT's documentation of its options (doxygen mode) as {name: {type, lo, hi, values}}."""
    import html
    import re

    out: dict[str, dict] = {}
    for block in re.split(r"\\anchor OPT_", doc)[1:]:
        name = block.split(None, 1)[0].strip()
        text = html.unescape(block)
        m = re.search(r"this (integer|real|string) option", text)
        if not m:
            continue
        info: dict = {"type": m.group(1)}
        if info["type"] == "string":
            vals = re.findall(r"^ - (\S+?):", text, flags=re.M)
            info["values"] = None if "*" in vals or not vals else vals
        else:
            r = re.search(r"valid range for this \w+ option is (.*?) and its default", text,
                          flags=re.S)
            rng = " ".join(r.group(1).split()) if r else "unrestricted"
            lo = re.search(r"(\S+) ([<≤]) " + re.escape(name) + r"\b", rng)
            hi = re.search(re.escape(name) + r" ([<≤]) (\S+)", rng)
            if lo and lo.group(1) not in ("-inf",):
                info["lo"], info["lo_strict"] = float(lo.group(1)), lo.group(2) == "<"
            if hi and hi.group(2) not in ("+inf", "inf"):
                info["hi"], info["hi_strict"] = float(hi.group(2)), hi.group(1) == "<"
        out[name] = info
    nlpsol = dict(re.findall(r'^> "(\w+)" +\[(OT_\w+)\]', doc, flags=re.M))
    return {"ipopt": out, "nlpsol": nlpsol}


def ipopt_options() -> dict[str, dict]:
    """IPOPT's documented options, asked of CasADi's IPOPT itself (a subprocess: IPOPT prints
    to C stdout) once and cached per CasADi version in the disk cache."""
    import json
    import os
    import subprocess
    import sys

    import casadi as ca

    from climbopt.mechanics.cache import cache_dir

    if _OPTIONS:
        return _OPTIONS
    folder = cache_dir()
    path = None if folder is None else folder / f"ipopt-options-{ca.__version__}.json"
    found = None
    if path is not None and path.is_file():
        try:
            found = json.loads(path.read_text())
        except (OSError, ValueError):
            found = None
        if not isinstance(found, dict) or not {"ipopt", "nlpsol"} <= set(found):
            found = None
    if not found:
        try:
            doc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True,
                                 text=True, timeout=120).stdout
        except (OSError, subprocess.SubprocessError):
            doc = ""
        found = _parse(doc)
        if len(found["ipopt"]) < 50 or len(found["nlpsol"]) < 20:
            import warnings

            warnings.warn("could not read IPOPT's option list from CasADi's IPOPT; "
                          "[backend] options are passed unchecked", stacklevel=2)
            return {}
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(f".{path.name}.{os.getpid()}")
                tmp.write_text(json.dumps(found))
                os.replace(tmp, path)
            except OSError:
                pass
    _OPTIONS.update(found["ipopt"])
    _OPTIONS.update(UNDOCUMENTED)
    _NLPSOL.update(found["nlpsol"])
    return _OPTIONS


def nlpsol_options(plugin: str) -> dict[str, str]:
    """CasADi nlpsol's options for ``plugin``: its own and every nlpsol's (name -> type)."""
    import casadi as ca

    ipopt_options()
    generic = {k: v for k, v in _NLPSOL.items() if k not in ca.nlpsol_options("ipopt")}
    own = {k: ca.nlpsol_option_type(plugin, k) for k in ca.nlpsol_options(plugin)}
    return {**generic, **own}


def check_ipopt_option(key: str, value, field: str) -> None:
    """A SpecError naming ``field`` unless ``key = value`` is an IPOPT option of its type and
    range (string options: one of IPOPT's values)."""
    from climbopt.errors import SpecError

    known = ipopt_options()
    if not known:  # the list could not be read: IPOPT itself will judge
        return
    info = known.get(key)
    if info is None:
        import difflib

        near = difflib.get_close_matches(key, known, n=3)
        hint = f"; did you mean {', '.join(near)}?" if near else ""
        raise SpecError(field, f"{key!r} is not an IPOPT option{hint} (IPOPT's options: "
                        "https://coin-or.github.io/Ipopt/OPTIONS.html)")
    tp = info["type"]
    if tp == "string":
        if not isinstance(value, str):
            raise SpecError(field, f"must be a string; got {value!r}")
        vals = info.get("values")
        if vals is not None and value.lower() not in [v.lower() for v in vals]:
            raise SpecError(field, f"must be one of {', '.join(map(repr, vals))}; got {value!r}")
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            (tp == "integer" and not isinstance(value, int)):
        raise SpecError(field, f"must be {'an integer' if tp == 'integer' else 'a number'}; "
                        f"got {value!r}")
    lo, hi = info.get("lo"), info.get("hi")
    if lo is not None and (value <= lo if info.get("lo_strict") else value < lo):
        raise SpecError(field, f"must be {'>' if info.get('lo_strict') else '>='} {lo:g}; "
                        f"got {value!r}")
    if hi is not None and (value >= hi if info.get("hi_strict") else value > hi):
        raise SpecError(field, f"must be {'<' if info.get('hi_strict') else '<='} {hi:g}; "
                        f"got {value!r}")


def check_nlpsol_option(plugin: str, key: str, value, field: str) -> None:
    """A dotted key goes to CasADi's nlpsol: its head must be one of nlpsol's options for
    ``plugin`` ("ipopt.<key>" is checked as an IPOPT option), a plain value of nlpsol's type."""
    from climbopt.errors import SpecError

    head, _, rest = key.partition(".")
    names = nlpsol_options(plugin)
    if not _NLPSOL:
        return
    if head not in names:
        import difflib

        near = difflib.get_close_matches(head, names, n=3)
        hint = f"; did you mean {', '.join(near)}?" if near else ""
        raise SpecError(field, f"{head!r} is not an option of CasADi's nlpsol ({plugin}){hint}")
    kind = names[head]
    if isinstance(value, dict) and kind == "OT_DICT" and not rest:
        if head == plugin == "ipopt":
            for k, v in value.items():
                check_ipopt_option(k, v, f"{field}.{k}")
        return
    if head == plugin == "ipopt" and rest:
        check_ipopt_option(rest, value, field)
    elif not rest and kind in ("OT_BOOL", "OT_INT", "OT_DOUBLE", "OT_STRING"):
        ok = {"OT_BOOL": isinstance(value, bool),
              "OT_INT": isinstance(value, int) and not isinstance(value, bool),
              "OT_DOUBLE": isinstance(value, (int, float)) and not isinstance(value, bool),
              "OT_STRING": isinstance(value, str)}[kind]
        if not ok:
            raise SpecError(field, f"nlpsol option {head!r} takes {kind[3:].lower()}; "
                            f"got {value!r}")
    elif rest and kind != "OT_DICT":
        raise SpecError(field, f"nlpsol option {head!r} is not a table; got {key!r}")
