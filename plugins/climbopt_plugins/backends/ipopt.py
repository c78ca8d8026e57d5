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
}


def from_ipopt(return_status: str) -> tuple[str, bool]:
    """(status, acceptable) of an IPOPT return status; anything unknown is ``failed``."""
    return _IPOPT.get(return_status, ("failed", False))
