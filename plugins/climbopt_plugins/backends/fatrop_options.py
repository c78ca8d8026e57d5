"""fatrop's options on the casadi backend (``[backend] solver = "fatrop"``; docs/fatrop.md):
which keys fatrop takes, the defaults, and the barrier start of a cold or a warm solve."""

from __future__ import annotations

#: fatrop options settable through nlpsol's ``fatrop`` dict (probed on casadi 3.8.2).
FATROP_OPTIONS = ("max_iter", "tol", "acceptable_iter", "mu_init", "print_level", "bound_push",
                  "bound_frac", "compl_inf_tol", "constr_viol_tol", "delta_c_stripe", "delta_w0",
                  "kappa_c", "tau_min", "theta_min")
#: Options of CasADi's fatrop nlpsol itself: Hessian convexification, structure debug files, and
#: CasADi's JIT of the derivatives fatrop's nlpsol generates (``jit = true, compiler = "shell"``:
#: gcc at every solver construction, 77 s for the small fixture; docs/fatrop.md).
NLPSOL_OPTIONS = ("convexify_strategy", "convexify_margin", "debug", "jit", "compiler",
                  "jit_options")
#: tol 1e-6 with compl_inf_tol 1e-7: the barrier stops at mu = 1e-8, which fatrop reaches on the
#: climb; at mu = 1e-9 (tol 1e-8) its Riccati steps need a regularisation of 10^1.5-10^2 and the
#: dual infeasibility stalls near 2e-6 (docs/fatrop.md).
DEFAULT_FATROP = {"max_iter": 2000, "tol": 1e-6, "compl_inf_tol": 1e-7, "print_level": 0}
#: warm starts (primal only: fatrop takes no multipliers): a moderate barrier, as for IPOPT
#: (climbopt_plugins.backends.ipopt);
#: mu_init = 1e-9 with pushes of 1e-9 stalled at the optimum.
WARM_FATROP = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}
#: cold starts: a large first barrier. With fatrop's own mu_init = 0.1 its regularisation grew
#: to 10^8.8 and the cold small fixture and dy = 50 mm failed; with 1.0 the nominal problem, the
#: small fixture and dy = 40 / 50 / 60 mm all end optimal (docs/fatrop.md).
COLD_FATROP = {"mu_init": 1.0}


#: IPOPT's log keys that the fatrop path honours: fatrop's output goes to ``output_file`` at
#: fatrop's ``print_level`` = ``file_print_level`` (default 5, as IPOPT's file level).
LOG_OPTIONS = ("output_file", "file_print_level")


def log_file(bk, options) -> tuple[str | None, int]:
    """Where fatrop's output goes (None: nowhere) and at which print level."""
    user = {**dict(bk.options.options), **dict(options or {})}
    path = user.get("output_file")
    return (None if path is None else str(path)), int(user.get("file_print_level", 5))


def flat(options: dict) -> dict:
    """``{"ipopt": {"tol": 1e-6}}`` (an ``[backend.options.ipopt]`` table, or ``--set
    backend.options.ipopt.tol=...``) as ``{"ipopt.tol": 1e-6}``; likewise for ``fatrop``."""
    out = {}
    for k, v in options.items():
        if k in ("ipopt", "fatrop") and isinstance(v, dict):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def fatrop_options(bk, options) -> tuple[dict, list[str]]:
    user = flat({**DEFAULT_FATROP, **dict(bk.options.options), **dict(options or {})})
    fopts, ignored, top = {}, [], {}
    for k, v in user.items():
        if k in LOG_OPTIONS:
            continue
        if "." in k:
            head, _, key = k.partition(".")
            if head == "fatrop":
                fopts[key] = v
            elif head == "ipopt":
                ignored.append(k)
            else:
                top[k] = v
        elif k in NLPSOL_OPTIONS:
            top[k] = v
        elif k in FATROP_OPTIONS:
            fopts[k] = float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v
        else:
            ignored.append(k)
    return {"fatrop": fopts, **top}, ignored


def with_barrier(fopts: dict, warm: bool) -> dict:
    """``fopts`` (fatrop's own options) with ``WARM_FATROP`` or ``COLD_FATROP`` for what they
    leave unset."""
    return {**(WARM_FATROP if warm else COLD_FATROP), **fopts}


def barrier_start(bk, options, warm: bool) -> dict:
    """fatrop's options for a cold or a warm start: the spec's and the caller's options, then
    the start's barrier defaults."""
    return with_barrier(fatrop_options(bk, options)[0]["fatrop"], warm)


_FATROP = {
    "SOLVER_RET_SUCCESS": "optimal",
    "SOLVER_RET_LIMITED": "max_iterations",
    "SOLVER_RET_INFEASIBLE": "infeasible",
}


def from_fatrop(unified_return_status: str, return_status=None) -> tuple[str, str]:
    """(status, return_status text) of a fatrop solve through CasADi: the unified status
    SOLVER_RET_SUCCESS -> optimal, SOLVER_RET_LIMITED (max_iter) -> max_iterations,
    SOLVER_RET_INFEASIBLE -> infeasible, fatrop's return code 1 (max_iter reached, restoration
    iterations included; CasADi reports it as SOLVER_RET_UNKNOWN) -> max_iterations, anything
    else -> failed. fatrop has no acceptable level.
    The text keeps fatrop's own return code, e.g. ``fatrop:0 (SOLVER_RET_SUCCESS)``."""
    status = _FATROP.get(unified_return_status, "failed")
    if status == "failed" and return_status == 1:  # fatrop's code 1: max_iter reached
        status = "max_iterations"
    return status, f"fatrop:{return_status} ({unified_return_status or 'unknown'})"
