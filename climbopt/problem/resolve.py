"""A spec's plugins resolved once, and the checks that need them.

:func:`climbopt.problem.spec.parse` checks a spec against the schema; :func:`resolve` then
instantiates its plugins (the morphology and its derived model, the phase sequence, objective,
transcription and the backend class) and checks what only they can tell: parameter values,
the start pose's length, contact names in force bounds, one segment count per phase, the
phases' contact groups, the transcription x backend pair and the initial-guess strategy. A run
resolves its spec once (the result is memoised per process), so validation and the build share
one model.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from climbopt.errors import SpecError
from climbopt.mechanics.model import Model
from climbopt.nlp.guess import BEST, STRATEGIES
from climbopt.plugin.interfaces import (
    Backend,
    Morphology,
    Objective,
    PhaseDef,
    PhaseSequence,
    Transcription,
)
from climbopt.plugin.registry import registry
from climbopt.problem.spec import Spec, apply_overrides, parse, read_toml

MAX_SEGMENTS = 400  # per phase; more is almost certainly a typo (and would not fit in memory)


@dataclass(frozen=True)
class Resolved:
    """A checked spec with its plugins: the objects every run builds its problem from."""

    spec: Spec
    morphology: Morphology
    model: Model
    phase_sequence: PhaseSequence
    phase_defs: tuple[PhaseDef, ...]
    objective: Objective
    transcription: Transcription
    backend_cls: type[Backend]  # a backend holds one NLP: a fresh instance per problem


_MEMO: dict[tuple[int, str], Resolved] = {}


def resolve(spec: Spec) -> Resolved:
    """The spec's plugins, instantiated and checked (memoised per process and registry)."""
    reg = registry()
    key = (id(reg), json.dumps(spec.to_dict(), sort_keys=True, default=str))
    if key in _MEMO:
        return _MEMO[key]
    mcls = reg.get("morphology", spec.morphology.name)
    morph = mcls(spec.morphology.options)
    info = reg.info("morphology", spec.morphology.name)
    who = f"morphology plugin {spec.morphology.name!r} (package {info.package})"
    if "g" not in (getattr(mcls, "params", None) or {}):
        raise SpecError("morphology.params", f"{who} declares no parameter 'g' (gravity, "
                        f"m/s^2), which the energies need; its params: "
                        f"{', '.join(getattr(mcls, 'params', None) or {}) or 'none'}")
    pose = spec.morphology.pose
    try:
        model = Model(morph, spec.morphology.params)
        if spec.morphology.damped is not None:
            model = _damped_model(spec, morph, model)
        if not isinstance(pose, tuple):  # the start pose must exist: nothing solved otherwise
            model.default_pose(pose)
    except (ValueError, NotImplementedError) as exc:
        if isinstance(exc, SpecError):
            raise
        where = "morphology.pose" if isinstance(pose, dict) else "morphology"
        raise SpecError(where, f"{who}: {exc}") from None
    except KeyError as exc:  # a parameter the declaration uses but params does not list
        raise SpecError("morphology.params", f"{who} uses parameter {exc.args[0]!r}, which "
                        f"its params do not declare (declared: "
                        f"{', '.join(mcls.params) or 'none'})") from None
    if isinstance(pose, tuple) and len(pose) != model.n:
        raise SpecError("morphology.pose", f"must list {model.n} numbers (q = "
                        f"{', '.join(model.coordinates)}); got {len(pose)}")
    for tname in ("force_min", "force_max"):
        for cname in (getattr(spec.limits, tname) or {}):
            if cname not in model.contacts:
                raise SpecError(f"limits.{tname}.{cname}", f"morphology {model.name!r} has no "
                                f"contact constraint {cname!r}; it has: "
                                f"{', '.join(model.contacts)}")
    _check_friction(spec, model)
    if spec.design is not None:
        check_design(spec, morph, model)
    ph = spec.phases
    seq = reg.get("phases", ph.name)(ph.options)
    phase_defs = tuple(seq.phases())
    _check_phases(spec, model, phase_defs)
    tcls = reg.get("transcription", spec.transcription.name)
    bcls = reg.get("backend", spec.backend.name)
    allowed = tcls.supported_backends(spec.transcription.options)
    if allowed is not None and bcls.name not in allowed:
        pairs = ", ".join(f"{tcls.name} x {b}" for b in allowed)
        raise SpecError("backend.name", f"transcription {tcls.name!r} does not run on backend "
                        f"{bcls.name!r}; supported pairs: {pairs}")
    bcls.check_transcription(tcls.name, spec.backend.options)
    bcls.check_limits(spec.limits, spec.backend.options)
    if spec.initial_guess.from_run is not None:
        check_warm_start(spec.initial_guess.from_run, model, phase_defs)
    strategy = spec.initial_guess.strategy
    if strategy not in STRATEGIES and strategy != BEST:
        raise SpecError("initial_guess.strategy", f"unknown strategy {strategy!r}; known: "
                        f"{', '.join([*STRATEGIES, BEST])}")
    out = Resolved(spec, morph, model, seq, phase_defs,
                   reg.get("objective", spec.objective.name)(spec.objective.options),
                   tcls(spec.transcription.options), bcls)
    if len(_MEMO) >= 16:
        _MEMO.pop(next(iter(_MEMO)))
    _MEMO[key] = out
    return out


def _damped_model(spec: Spec, morph: Morphology, model: Model) -> Model:
    """The model with only ``morphology.damped`` damped: each name a joint the morphology
    damps, listed once."""
    from climbopt.mechanics.derive import damped_joints

    known = damped_joints(model.sym.decl)
    seen: set[str] = set()
    for i, name in enumerate(spec.morphology.damped or ()):
        if name not in known:
            raise SpecError(f"morphology.damped[{i}]", f"morphology {model.name!r} damps no "
                            f"joint {name!r}; its damped joints: {', '.join(known) or 'none'}")
        if name in seen:
            raise SpecError(f"morphology.damped[{i}]", f"{name!r} is listed twice")
        seen.add(name)
    return Model(morph, spec.morphology.params, spec.morphology.damped)


def check_design(spec: Spec, morph: Morphology, model: Model) -> None:
    """A design question needs the start pose as a function of the parameters: solved from
    the morphology's declared targets (not a fixed ``morphology.pose`` list, not an analytic
    ``default_pose``), which the NLP then imposes at its first node; and solvable at each free
    parameter's bounds (the others at the spec's values)."""
    from climbopt.mechanics.pose import solve_pose

    pose = spec.morphology.pose
    if isinstance(pose, tuple):
        raise SpecError("morphology.pose", "a fixed start pose (a list q) cannot follow free "
                        "morphology parameters ([design]): give the pose parameters as a table "
                        "(or none), the start pose is then solved with the parameters in the NLP")
    if model.sym.decl.pose is None or morph.default_pose(model.params) is not None:
        raise SpecError("design", f"morphology {model.name!r} gives its start pose in closed "
                        "form (default_pose) rather than as declared targets (Declaration.pose), "
                        "which the NLP needs to move the pose with free parameters")
    for d in spec.design.params:
        for end, v in (("min", d.min), ("max", d.max)):
            try:
                solve_pose(morph, {**model.params, d.name: v}, pose)
            except ValueError as exc:
                raise SpecError(f"design.params.{d.name}.{end}", f"at {d.name} = {v:g} "
                                f"{d.unit}: {exc}") from None


def _check_friction(spec: Spec, model: Model) -> None:
    for point in spec.limits.friction or {}:
        try:
            model.friction_contacts(point)
        except ValueError as exc:
            raise SpecError(f"limits.friction.{point}", str(exc)) from None


def check_warm_start(folder: str, model: Model, phase_defs: tuple[PhaseDef, ...]) -> None:
    """A warm-start folder (``initial_guess.from``) must hold a readable solution of this
    schema, of the same coordinates, actuators and phase sequence: checked before anything is
    built."""
    from climbopt.runs.solution import Solution, check_arrays

    try:
        a = Solution.load(folder).arrays
        check_arrays(a, f"{folder}/solution.npz")
    except ValueError as exc:
        raise SpecError("initial_guess.from", str(exc)) from None
    for key, want in (("coordinates", model.coordinates), ("actuated", model.actuated),
                      ("phase_names", [p.name for p in phase_defs])):
        got = [str(x) for x in a[key]]
        if got != list(want):
            what = {"coordinates": "coordinates (another morphology)",
                    "actuated": "actuated coordinates", "phase_names": "phases"}[key]
            raise SpecError("initial_guess.from", f"{folder!r} is a solution with other "
                            f"{what}: {', '.join(got)}; this spec has {', '.join(want)}")


def _check_phases(spec: Spec, model: Model, phase_defs: tuple[PhaseDef, ...]) -> None:
    name, segments = spec.phases.name, spec.phases.segments
    seg_list = (segments,) * len(phase_defs) if isinstance(segments, int) else segments
    if len(seg_list) != len(phase_defs):
        raise SpecError("phases.segments", f"needs one count per phase ({len(phase_defs)}: "
                        f"{', '.join(p.name for p in phase_defs)}); got {len(seg_list)}")
    for i, s in enumerate(seg_list):
        if not 1 <= s <= MAX_SEGMENTS:
            raise SpecError("phases.segments", f"each count must be 1..{MAX_SEGMENTS}; "
                            f"got {s} for phase {phase_defs[i].name!r}")
    for pd in phase_defs:
        for g in pd.contacts:
            if g != "all" and g not in model.contact_groups:
                raise SpecError("phases.name", f"phase {pd.name!r} of {name!r} holds contact "
                                f"group {g!r}, which morphology {model.name!r} lacks (groups: "
                                f"{', '.join(model.contact_groups)})")
    _check_durations(spec, phase_defs)


def _check_durations(spec: Spec, phase_defs: tuple[PhaseDef, ...]) -> None:
    """``phases.durations``: phases of the sequence, each held at a positive duration (s),
    together shorter than the stride (all of it when every phase is held)."""
    held = spec.phases.durations or {}
    names = [p.name for p in phase_defs]
    for k, v in held.items():
        if k not in names:
            raise SpecError(f"phases.durations.{k}", f"{spec.phases.name!r} has no phase {k!r}; "
                            f"its phases: {', '.join(names)}")
        if not (math.isfinite(v) and v > 0):
            raise SpecError(f"phases.durations.{k}", f"must be a duration > 0 s; got {v!r}")
    if not held:
        return
    t, total = spec.task, sum(held.values())
    lo, hi = ((t.stride_time_min, t.stride_time_max) if t.free_time
              else (t.stride_time, t.stride_time))
    if len(held) == len(names) and not lo - 1e-12 <= total <= hi + 1e-12:
        raise SpecError("phases.durations", f"every phase is held, so they must add up to the "
                        f"stride time ({lo:g}..{hi:g} s); they add up to {total:g} s")
    if len(held) < len(names) and total >= hi:
        raise SpecError("phases.durations", f"the held phases take {total:g} s, leaving no time "
                        f"for the others within the stride time (at most {hi:g} s)")


def validate(data: dict[str, Any], base_dir: Path | None = None) -> Spec:
    """Validate raw spec data into a Spec: the schema, then everything its plugins check."""
    spec = parse(data, base_dir)
    resolve(spec)
    return spec


def load_spec(path, overrides=()) -> Spec:
    """Read, override and validate a spec file."""
    return validate(apply_overrides(read_toml(path), overrides), base_dir=Path(path).parent)
