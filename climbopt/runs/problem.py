"""spec -> resolved plugins -> OCP -> transcribed NLP (a stage structure) -> solved -> numbers.

``Problem(spec)`` resolves the spec's plugins once (:func:`climbopt.problem.resolve.resolve`,
the symbolic model once per process) and builds the NLP; ``solve()`` runs the backend and
returns a :class:`climbopt.runs.solution.Solution` with the nodes, torques, contact forces and
the NLP-side figures of the summary (:mod:`climbopt.runs.extract`; re-simulation is added by
:mod:`climbopt.runs.verify`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from climbopt.nlp.guess import apply_guess, strategies
from climbopt.nlp.objective_context import ObjectiveContext
from climbopt.nlp.result import BackendResult
from climbopt.nlp.stages import StageStructure
from climbopt.problem.ocp import build_ocp
from climbopt.problem.resolve import resolve
from climbopt.problem.spec import Spec
from climbopt.runs.extract import Checked, active_report, extract
from climbopt.runs.solution import Solution


class Problem:
    """One spec's NLP on a fresh backend instance."""

    def __init__(self, spec: Spec,
                 refine: Mapping[tuple[int, int] | str, Mapping[str, Any]] | None = None):
        """Build ``spec``'s NLP; ``refine`` overrides the state resolution of single segments,
        keyed by (phase index, segment index), e.g. ``{(0, 3): {"intervals": 2}}``, or by
        ``"phase/segment"`` as a summary's ``resolution["refined"]`` writes them
        (``{"push/3": {"intervals": 2}}``)."""
        t0 = time.perf_counter()
        self.resolved = r = resolve(spec)
        self.spec, self.model = spec, r.model
        self.ocp = build_ocp(spec, self.model, r.phase_defs)
        self.transcription, self.objective = r.transcription, r.objective
        self.backend = r.backend_cls(spec.backend.options)
        index = {ph.name: i for i, ph in enumerate(self.ocp.phases)}
        self.refine = {_segment_key(k, index): dict(v) for k, v in (refine or {}).items()}
        self.structure: StageStructure = self.transcription.transcribe(self.ocp, self.backend,
                                                                       self.refine)
        self.backend.minimize(self.objective.expression(
            ObjectiveContext(self.structure, self.backend)))
        if self.objective.separable:
            self.structure.objective_of = self._objective_of
        self.backend.bind_structure(self.structure)
        apply_guess(strategies(spec.initial_guess.strategy)[0], self.structure, self.backend)
        self.checked: list[Checked] = []
        self.build_seconds = time.perf_counter() - t0

    def _objective_of(self, stages: Sequence[int]) -> Any:
        return self.objective.expression(ObjectiveContext(self.structure, self.backend, stages))

    def solve(self, options: dict[str, Any] | None = None, warm_start=None) -> Solution:
        """Solve from ``warm_start``, or cold from the spec's initial guess. For the guess
        ``best`` every named strategy is solved in turn and the lowest-CoT optimum kept (ties:
        the strategies' order); the summary's ``guesses`` lists each (``iterations`` and
        ``solve_seconds`` are the kept solve's, ``multistart_seconds`` all of them)."""
        names = strategies(self.spec.initial_guess.strategy)
        if warm_start is not None or len(names) == 1:
            return self.extract(self.backend.solve(options or {}, warm_start=warm_start))
        tried, rows = [], []
        for name in names:
            apply_guess(name, self.structure, self.backend)
            sol = self.extract(self.backend.solve(options or {}))
            s = sol.summary
            tried.append((sol, self.checked))
            rows.append({"guess": name, "status": s["status"], "cot": s["cot"],
                         "iterations": s["iterations"], "solve_seconds": s["solve_seconds"],
                         "restarts": len(s.get("restarts") or [])})
        ok = [(r["cot"], i) for i, r in enumerate(rows) if r["status"] == "optimal"]
        best = min(ok)[1] if ok else 0
        sol, self.checked = tried[best]
        for i, r in enumerate(rows):
            r["best"] = i == best
        sol.summary.update(guesses=rows, guess=rows[best]["guess"],
                           multistart_seconds=sum(r["solve_seconds"] for r in rows))
        return sol

    def extract(self, res: BackendResult) -> Solution:
        """The Solution of a backend result; keeps every constraint block's checked values."""
        sol, self.checked = extract(self.structure, res, self.spec, self.build_seconds,
                                    self.objective.work_counting())
        sol.summary["resolution"] = self.resolution()
        return sol

    def resolution(self) -> dict[str, Any]:
        """The two resolutions, named apart: the control parametrisation (constant-torque
        pieces per phase, ``phases.segments``) and the state resolution inside each piece (the
        transcription's default, and every segment refined away from it)."""
        default = self.transcription.resolution()
        refined = {f"{self.ocp.phases[s.phase].name}/{s.seg}": s.resolution
                   for s in self.structure.segments() if s.resolution != default}
        return {"torque_pieces": [ph.segments for ph in self.ocp.phases], "state": default,
                "refined": refined}

    def refined_as(self, resolution: Mapping[str, Any]) -> Problem:
        """This spec's NLP with the state resolution a solution's summary reports
        (``resolution["refined"]``, as :meth:`resolution` writes it): the NLP a certified
        answer was solved on. ``self`` when nothing was refined."""
        refined = (resolution or {}).get("refined") or {}
        return Problem(self.spec, refined) if refined else self

    def active_report(self, tol: float = 1e-6) -> dict[str, Any]:
        """Which torque, power, force and wall limits are hit, per phase (from the last solve)."""
        return active_report(self.checked, tol)


def _segment_key(key: tuple[int, int] | str, index: Mapping[str, int]) -> tuple[int, int]:
    """(phase index, segment index) of a ``refine`` key: a pair as it is, ``"phase/segment"``
    through the phases' names."""
    if isinstance(key, str):
        phase, _, seg = key.rpartition("/")
        return index[phase], int(seg)
    return key


def start_resolution(spec: Spec, source: Solution | None) -> dict[str, Any] | None:
    """The state resolution a certified run warm-started from ``source`` begins at. With
    ``accuracy.warm_resolution = "source"``: the source's own (its refined segments,
    ``resolution["refined"]``) when both runs have the same phase sequence with the same
    torque pieces and the same transcription, as the points of a sweep's chain do. The
    certification then starts where the neighbour's ended, and the warm start carries the NLP's
    vectors and multipliers whole. ``None`` (the transcription's default) otherwise: the
    default ``"default"``, an uncertified run (``accuracy.mesh = "paper"``), any other source."""
    acc = spec.accuracy
    if source is None or not acc.certify or acc.warm_resolution != "source":
        return None
    saved, own = source.summary.get("spec") or {}, spec.to_dict()
    if any(saved.get(k) != own[k] for k in ("phases", "transcription")):
        return None
    return dict((source.summary.get("resolution") or {}).get("refined") or {}) or None
