"""Initial-guess strategies: named and deterministic (the climb has several local optima).

- ``default``: the body rises along a smooth step (3 s^2 - 2 s^3) from the start pose to the
  final pose over the whole stride, joints held; velocities consistent with that path; torques,
  slacks and contact forces zero; equal steps h in every phase.
- ``hold``: the push holds the start pose, the flight moves linearly to the final pose, the
  landing holds it.
- ``linear``: the body moves along a straight line at constant speed from the start pose to the
  final pose over the whole stride, joints held (velocities constant; the rest as ``default``).
- ``best``: every strategy above, one after the other on the same NLP; the lowest CoT among the
  optimal solves is kept (ties: the order above). The climb has several local optima, and no
  single guess finds the best at every task (docs/accuracy.md, "The best local optimum").
"""

from __future__ import annotations

import numpy as np

from climbopt.nlp.stages import StageStructure


def _frac(st: StageStructure, iph: int, frac: float) -> float:
    segs = [ph.segments for ph in st.ocp.phases]
    return (sum(segs[:iph]) + frac * segs[iph]) / sum(segs)


def _smooth(st, iph, frac):
    ocp = st.ocp
    s = _frac(st, iph, frac)
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    q = q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)
    qd = (q1 - q0) * (6 * s - 6 * s**2) / ocp.dt
    return q, qd


def _hold(st, iph, frac):
    ocp = st.ocp
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    nph = len(ocp.phases)
    if not ocp.phases[iph].contacts:
        segs = [ph.segments for ph in ocp.phases]
        tf = ocp.dt * segs[iph] / sum(segs)
        return q0 + (q1 - q0) * frac, (q1 - q0) / tf
    if iph == nph - 1 or iph > 0 and any(not p.contacts for p in ocp.phases[:iph]):
        return q1, np.zeros_like(q1)
    return q0, np.zeros_like(q0)


def _linear(st, iph, frac):
    ocp = st.ocp
    s = _frac(st, iph, frac)
    q0, q1 = ocp.qi(ocp.q_start), ocp.qi(ocp.q_end)
    return q0 + (q1 - q0) * s, (q1 - q0) / ocp.dt


STRATEGIES = {"default": _smooth, "hold": _hold, "linear": _linear}
#: the strategy that solves from every named one and keeps the best optimum
#: (climbopt.runs.problem.Problem.solve)
BEST = "best"


def strategies(strategy: str) -> list[str]:
    """The named strategies a spec's ``initial_guess.strategy`` solves from: all of
    ``STRATEGIES`` in their order for ``"best"``, else the one named."""
    return list(STRATEGIES) if strategy == BEST else [strategy]


def apply_guess(strategy: str, st: StageStructure, backend) -> None:
    """Set the initial value of every node and interior state (role q / qd) from the
    strategy's path at its place in time, and every phase's step h to dt / (all segments), or
    its held duration's step (``phases.durations``; the others then share what is left)."""
    path = STRATEGIES[strategy]
    ocp = st.ocp
    for v in st.variables:
        if v.role in ("q", "qd"):
            q, qd = path(st, v.phase, v.frac)
            backend.set_initial(v.handle, q if v.role == "q" else qd)
        elif v.role == "h":  # dt / total, less what held durations take (OCP.step_guess)
            backend.set_initial(v.handle, ocp.step_guess(ocp.phases[v.phase]))


def design_x(x: np.ndarray, summary: dict, st: StageStructure) -> np.ndarray:
    """A saved NLP x for this NLP where the two differ in their design variables ([design],
    climbopt.nlp.design, declared first: x[0:n]): the saved block dropped, this NLP's put in,
    at the saved values where it chose the same parameters, else at the spec's. Multipliers do
    not carry over (the design question adds its own rows)."""
    chosen = summary.get("design") or {}
    rest = np.asarray(x, float)[len(chosen):]
    if st.design is None:
        return rest
    ocp = st.ocp
    head = [ocp.units.to_internal(chosen[n], u) if n in chosen else float(ocp.p[i])
            for n, u, i in zip(st.design.names, st.design.units, st.design.index)]
    return np.concatenate([head, rest])


def warm_start_from(sol, problem) -> dict:
    """A warm start from a saved solution: the NLP vectors, multipliers included, where the
    NLPs match in size (x alone where they differ only in their design variables:
    :func:`design_x`); otherwise the saved nodes interpolated onto this mesh (per phase, by the
    fraction of the phase's duration) as the backend's initial values, and an empty warm start
    (start there: ``initial_guess.strategy`` does not replace it with its own guesses)."""
    a = sol.arrays
    backend, st, ocp = problem.backend, problem.structure, problem.ocp
    saved = list(sol.summary.get("design") or {})
    same = saved == list(st.design.names if st.design is not None else ())
    if "nlp_x" in a and a["nlp_x"].size == st.n_variables and same:
        return {"x": a["nlp_x"], "lam_x": a.get("nlp_lam_x"), "lam_g": a.get("nlp_lam_g")}
    if "nlp_x" in a and not same:  # a design question asked in one run, not the other
        x = design_x(a["nlp_x"], sol.summary, st)
        if x.size == st.n_variables:
            return {"x": x}
    t, q, qd, ph = a["t"], a["q"], a["qd"], a["phase"]
    tau, seg_ph = a["tau"], a["seg_phase"]
    for v in st.variables:
        idx = np.where(ph == v.phase)[0]
        if idx.size == 0:
            continue
        tt = (t[idx] - t[idx[0]]) / max(t[idx[-1]] - t[idx[0]], 1e-300)
        if v.role in ("q", "qd"):
            src = q if v.role == "q" else qd
            val = np.array([np.interp(v.frac, tt, src[idx, i]) for i in range(src.shape[1])])
            backend.set_initial(v.handle, ocp.qi(val) if v.role == "q" else ocp.qdi(val))
        elif v.role == "tau":
            segs = np.where(seg_ph == v.phase)[0]
            k = segs[min(int(v.frac * len(segs)), len(segs) - 1)]
            backend.set_initial(v.handle, tau[k] / ocp.f("N m"))
        elif v.role == "h":
            dur = t[idx[-1]] - t[idx[0]]
            backend.set_initial(v.handle, dur / ocp.phases[v.phase].segments / ocp.f("s"))
        elif v.role == "design" and st.design is not None:  # [design]: the saved optimum's
            saved = sol.summary.get("design") or {}
            if set(st.design.names) <= set(saved):
                backend.set_initial(v.handle, [ocp.units.to_internal(saved[n], u) for n, u
                                               in zip(st.design.names, st.design.units)])
    return {}  # the initial values set above are the start


def interpolate_point(src: StageStructure, x_src: np.ndarray, dst: StageStructure
                      ) -> np.ndarray:
    """A primal point for ``dst`` from the point ``x_src`` of ``src``, an NLP of the same
    problem at another resolution: a variable that ``src`` has too (same name and size) keeps
    its value; every other takes the values of ``src``'s variables of the same role and phase,
    interpolated linearly in their place in the phase (``frac``); a variable whose role ``src``
    lacks is 0."""
    x_src = np.asarray(x_src, float)
    named = {(v.name, v.size): v for v in src.variables}
    table: dict[tuple[str, int, int], tuple[np.ndarray, np.ndarray]] = {}
    groups: dict[tuple[str, int, int], list] = {}
    for v in src.variables:
        groups.setdefault((v.role, v.phase, v.size), []).append(v)
    for key, vs in groups.items():
        vs = sorted(vs, key=lambda v: v.frac)
        table[key] = (np.array([v.frac for v in vs]),
                      np.array([x_src[v.offset:v.offset + v.size] for v in vs]))
    out = np.zeros(dst.n_variables)
    for v in dst.variables:
        same = named.get((v.name, v.size))
        if same is not None:
            out[v.offset:v.offset + v.size] = x_src[same.offset:same.offset + same.size]
            continue
        key = (v.role, v.phase, v.size)
        if key not in table:
            continue
        fr, vals = table[key]
        out[v.offset:v.offset + v.size] = [np.interp(v.frac, fr, vals[:, i])
                                           for i in range(v.size)]
    return out
