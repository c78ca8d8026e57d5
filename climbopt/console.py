"""What ``climbopt run`` prints: the summary of one run, a line a figure (SI units)."""

from __future__ import annotations

from pathlib import Path


def print_summary(s: dict, folder: Path) -> None:
    def g(k, fmt="{:.4g}"):
        v = s.get(k)
        return fmt.format(v) if isinstance(v, (int, float)) else str(v)

    from climbopt.runs.explain import why

    print(f"status        {s.get('status')}  ({s.get('return_status', '')})")
    if s.get("status") != "optimal":
        for line in why(s, folder):
            print(line)
        print("              not a solution: the figures below are the solver's last iterate")
    print(f"CoT           {g('cot')}   (objective {g('objective')})")
    from climbopt.labels import work_shares

    print("work shares   " + work_shares(s))
    print(f"flight        {g('flight_fraction', '{:.0%}')} of the stride; lift-off dx "
          f"{s.get('liftoff_dx', float('nan')) * 1e3:.2f} mm")
    task = (s.get("spec") or {}).get("task") or {}
    if task.get("stride_time_min") is not None:  # a free stride time: what the optimum chose
        print(f"stride time   {g('stride_time')} s, chosen in [{task['stride_time_min']:g}, "
              f"{task['stride_time_max']:g}] s; velocity {g('velocity')} m/s")
    for line in design_lines(s):
        print(line)
    print(f"peak torque   {g('peak_torque')} N m; peak power {g('peak_power')} W (NLP), "
          f"{g('peak_power_resim')} W (re-simulated)")
    print(f"solve         {s.get('iterations')} iterations, {g('solve_seconds', '{:.2f}')} s "
          f"(build {g('build_seconds', '{:.2f}')} s); {s.get('n_variables')} variables, "
          f"{s.get('n_constraints')} constraints; max violation {g('max_violation', '{:.1e}')}")
    for r in s.get("restarts") or []:
        opts = ", ".join(f"{k} = {v}" for k, v in (r.get("options") or {}).items())
        print(f"restarted     after {r.get('iterations')} iterations ({r.get('why')}), again "
              f"with {opts or 'the solver settings of the spec, unwatched'}")
    print(f"re-simulation body {g('resim_error_m', '{:.2e}')} m, angle "
          f"{g('resim_error_rad', '{:.2e}')} rad, joint rates {g('resim_error_rate', '{:.3g}')}"
          f" rad/s; impact {g('impact_error', '{:.1e}')}")
    if "penetration_m" in s:
        print(f"wall          deepest {s['penetration_m'] * 1e3:.2f} mm into it"
              + (f" ({s['penetration_shape']})" if s.get("penetration_m") else ""))
    if s.get("guesses"):
        print("guesses       " + ", ".join(
            f"{r['guess']} " + (f"{r['cot']:.4g}" if r["status"] == "optimal" else r["status"])
            + f" ({r['iterations']} it)" for r in s["guesses"]) + f": {s.get('guess')} kept"
              + f" ({s.get('multistart_seconds', 0.0):.1f} s in all)")
    if "certified" in s:
        for line in _levels(s):
            print(line)
        print(_certificate_line(s))
    line = sensitivity_line(s)
    if line:
        print(line)
    print(f"saved         {folder}")


def design_lines(s: dict) -> list[str]:
    """A line a design variable ([design]): its optimal value, its bounds, and whether it sits
    at one of them (the answer is then the bound's, not an interior optimum)."""
    lo, hi = s.get("design_min") or {}, s.get("design_max") or {}
    out = []
    for name, v in (s.get("design") or {}).items():
        a, b = lo.get(name, float("nan")), hi.get(name, float("nan"))
        tol = 1e-6 * (b - a)
        at = " (at its lower bound)" if v - a <= tol else (
            " (at its upper bound)" if b - v <= tol else "")
        out.append(f"design        {name} = {v:.6g}, chosen in [{a:g}, {b:g}]{at}")
    return out


def sensitivity_line(s: dict, top: int = 4) -> str | None:
    """The largest elasticities (p / J) dJ/dp of an optimum, or why there are none."""
    meta = s.get("sensitivity")
    if not meta:
        return None
    if not meta.get("available"):
        return f"sensitivity   not computed: {meta.get('why')}"
    el = sorted((s.get("elasticity") or {}).items(), key=lambda kv: -abs(kv[1]))[:top]
    return ("sensitivity   (p/J) dJ/dp: " + ", ".join(f"{k} {v:+.3g}" for k, v in el)
            + f" ({meta.get('seconds', 0.0):.1f} s; sensitivity.png)")


def _levels(s: dict) -> list[str]:
    """One line per refinement level of a certified run (docs/accuracy.md)."""
    out = []
    for lv in s.get("refinement", []):
        head = (f"level {lv['level']:<7} {lv.get('n_variables')} variables, "
                f"{lv.get('refined_segments', 0)} segments refined"
                f"{' (re-check)' if lv.get('recheck') else ''}: {lv.get('status')}")
        if lv.get("status") == "optimal":
            head += (f", CoT {lv['cot']:.4g}, {lv.get('iterations')} it"
                     f"{' (restarted)' if lv.get('restarts') else ''}, "
                     f"{lv.get('seconds', float('nan')):.1f} s")
        if "joint_rate" in lv:
            head += (f"; joint rates {lv['joint_rate']:.3g} rad/s, power "
                     f"{lv['power']:+.1%}, force {lv['force']:.1e} N, wall "
                     f"{lv['wall']:.1e} m; {lv.get('missed', 0)} segments over")
        out.append(head)
    return out


def _certificate_line(s: dict) -> str:
    """One line on a certified run: met or not, after how many levels, the worst figures."""
    a, levels = s.get("accuracy", {}), len(s.get("refinement", []))
    if s.get("status") != "optimal" and "body" not in a:
        again = any(lv.get("recheck") for lv in s.get("refinement", []))
        return (f"certified     no: level {levels - 1} ended {s.get('status')}"
                + (" (re-checked at the finer state resolution)" if again else "")
                + ", so there is no answer to check")
    worst = (f"body {a.get('body', float('nan')):.1e} m, joint rates "
             f"{a.get('joint_rate', float('nan')):.3g} rad/s, power "
             f"{a.get('power', float('nan')):+.1%} of its bound, force "
             f"{a.get('force', float('nan')):.1e} N, wall {a.get('wall', float('nan')):.1e} m")
    if s["certified"]:
        return f"certified     yes, after {levels - 1} refinement(s): {worst}"
    missed = ", ".join(f"{m['segment']} ({'/'.join(m['over'])})" for m in a.get("missed", []))
    return (f"certified     NO after {levels - 1} refinement(s): {worst}; over the tolerances: "
            f"{missed or 'the solve did not end optimal'}")
