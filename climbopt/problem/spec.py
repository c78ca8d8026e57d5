"""The run spec: TOML in, validated frozen dataclasses out (all SI).

Sections: [experiment], [morphology], [task], [limits], [phases], [objective],
[transcription], [backend], [initial_guess], [accuracy], [design], [sweep]. A missing section
takes its defaults, which together are the paper's nominal climb. Plugin sections hold ``name``
plus the options the plugin declares (its ``Options`` dataclass).
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from climbopt import options as opt
from climbopt.errors import SpecError
from climbopt.problem.design import DesignSpec, parse_design
from climbopt.problem.names import NAME_MAX, check_experiment_name  # noqa: F401 (re-exported)

SECTIONS = ("experiment", "morphology", "task", "limits", "phases", "objective",
            "transcription", "backend", "initial_guess", "accuracy", "sweep", "design")


@dataclass(frozen=True)
class ExperimentSpec:
    name: str = "climbopt"


@dataclass(frozen=True)
class MorphologySpec:
    """[morphology]: the plugin's name, parameter overrides (SI), an optional start pose, the
    damped joints and the plugin's options (its ``Options`` dataclass: the table's other keys).

    ``pose`` is either a full q (a list, SI) or a table of the morphology's pose parameters
    (``Morphology.pose_params``, e.g. ``{ body_x = 0.012, pitch = 0.1 }``; the others keep their
    defaults), from which the core solves q (climbopt.mechanics.pose). ``damped`` lists the
    joints that carry their declared damping (eq. 4-5); the others are undamped. None: every
    joint as the morphology declares it (the paper: r on A, B and C)."""

    name: str = "tail"
    params: dict[str, float] = field(default_factory=dict)
    pose: tuple[float, ...] | dict[str, float] | None = None
    damped: tuple[str, ...] | None = None
    options: Any = None


@dataclass(frozen=True)
class TaskSpec:
    jump_height: float = opt.num(0.066, "m", "dy, the height gained per stride", min=0.0,
                                 strict=True)
    stride_time: float = opt.num(0.1375, "s", "dt, the stride duration (with stride_time_min "
                                 "and stride_time_max: its initial guess)", min=0.0, strict=True)
    #: a free stride time: the optimiser chooses dt within [stride_time_min, stride_time_max]
    #: (both or neither), hence the climbing velocity dy / dt (docs/design.md)
    stride_time_min: float | None = field(default=None, metadata={
        "unit": "s", "doc": "free stride time: its lower bound", "min": 0.0, "strict": True})
    stride_time_max: float | None = field(default=None, metadata={
        "unit": "s", "doc": "free stride time: its upper bound", "min": 0.0, "strict": True})

    def __post_init__(self):
        lo, hi = self.stride_time_min, self.stride_time_max
        if (lo is None) != (hi is None):
            missing = "stride_time_max" if hi is None else "stride_time_min"
            raise SpecError(f"task.{missing}", "a free stride time needs both stride_time_min "
                            "and stride_time_max (s)")
        if lo is not None and not lo <= self.stride_time <= hi:
            raise SpecError("task.stride_time", f"the initial guess of a free stride time must "
                            f"lie in [stride_time_min, stride_time_max] = [{lo:g}, {hi:g}] s; "
                            f"got {self.stride_time:g}")

    @property
    def free_time(self) -> bool:
        """Whether the optimiser chooses the stride time."""
        return self.stride_time_min is not None


@dataclass(frozen=True)
class LimitsSpec:
    torque_max: float = opt.num(0.23, "N m", "|tau_i| bound", min=0.0, strict=True)
    power_max: float = opt.num(0.5, "W", "mechanical power bound", min=0.0, strict=True)
    power_limit: Literal["per_actuator", "shared"] = "per_actuator"
    #: what stays out of the wall (x >= 0) while not in contact: the morphology's contact
    #: points (the paper: foot and tail tip) or every declared shape (body ellipse, knee, ...)
    wall: Literal["contact_points", "shapes"] = "shapes"
    #: also impose the power and contact-force bounds at each torque piece's first point,
    #: under its own torque (where the forces jump with the torque), not only inside it
    piece_starts: bool = True
    #: also impose them at each torque piece's last point, under its own torque: where the
    #: push's power and the tail's force peak (a joint speeds up under a constant torque)
    piece_ends: bool = True
    force_min: dict[str, float] | None = None  # None: the morphology's defaults
    force_max: dict[str, float] | None = None
    #: where the bounded power is measured: at the motor, tau_i qd_i (what the actuator
    #: delivers, the damping loss r qd_i^2 included; eq. 17's slacks), or at the link,
    #: (tau_i - r_i qd_i) qd_i (what reaches the limbs after the damping)
    power_at: Literal["motor", "link"] = "motor"
    #: |P_i| <= P_max ("two_sided": braking counts against the limit too) or only
    #: P_i <= P_max ("positive": an actuator may absorb any power)
    power_bound: Literal["two_sided", "positive"] = "two_sided"
    #: friction cones by contact point: |lam_t| <= mu lam_n (lam_n >= 0: the point cannot
    #: pull), the point's x contact the normal and its y contact the tangent; None: no cone
    #: (the paper: the foot's force is unbounded, claws that pull)
    friction: dict[str, float] | None = field(default=None, metadata={
        "unit": "1", "doc": "friction coefficient mu by contact point", "min": 0.0})


@dataclass(frozen=True)
class PhasesSpec:
    name: str = "stance-flight-stance"
    segments: int | tuple[int, ...] = 10
    options: Any = None
    #: durations held fixed, s, by phase name (e.g. {push = 0.0085}); the others stay free
    #: (checked against the phase sequence in climbopt.problem.resolve._check_durations)
    durations: dict[str, float] | None = None


@dataclass(frozen=True)
class PluginSection:
    name: str
    options: Any = None


@dataclass(frozen=True)
class InitialGuessSpec:
    strategy: str = "best"
    from_run: str | None = None  # TOML key: from


@dataclass(frozen=True)
class AccuracySpec:
    """[accuracy]: the tolerances a certified answer meets along its re-simulated motion, and
    how far the state resolution may be refined to meet them (docs/accuracy.md)."""

    #: "certified": certify, bounds at piece starts too, every shape out of the wall (the
    #: defaults); "paper": the paper's reading, uncertified, bounds at the collocation points
    #: only, foot and tail tip out of the wall (PAPER_MESH)
    mesh: Literal["certified", "paper"] = "certified"
    certify: bool = True
    body: float = opt.num(1e-4, "m", "body position, re-simulated against the NLP's nodes",
                          min=0.0, strict=True)
    joint_rate: float = opt.num(1.0, "rad/s", "joint rates, re-simulated against the nodes",
                                min=0.0, strict=True)
    power: float = opt.num(0.01, "1", "re-simulated power above its bound, relative", min=0.0)
    force: float = opt.num(1e-4, "N", "a contact force beyond its bound along the motion",
                           min=0.0)
    wall: float = opt.num(1e-4, "m", "a kept-out shape inside the wall along the motion",
                          min=0.0)
    max_levels: int = opt.num(4, "1", "refinements of the state resolution at most", min=0,
                              max=8)
    samples: int = opt.num(20, "1", "re-simulation samples per segment", min=2, max=1000)
    #: an infeasible first level is solved once more with every segment at the next finer
    #: state resolution (a level of its own), so that "infeasible" is not a coarse-mesh verdict
    recheck: bool = True
    #: where a certified run warm-started from another (``initial_guess.from``, every point of a
    #: sweep's chain) begins: "default", the transcription's default state resolution, as a
    #: cold run; "source", the source run's own (its refined segments, when both have the same
    #: phases and transcription), so that its optimum and multipliers carry over whole and the
    #: refinement starts where the source's ended (climbopt.runs.problem.start_resolution)
    warm_resolution: Literal["default", "source"] = "default"


@dataclass(frozen=True)
class Spec:
    experiment: ExperimentSpec = ExperimentSpec()
    morphology: MorphologySpec = MorphologySpec()
    task: TaskSpec = TaskSpec()
    limits: LimitsSpec = LimitsSpec()
    phases: PhasesSpec = PhasesSpec()
    objective: PluginSection = PluginSection("cot")
    transcription: PluginSection = PluginSection("collocation")
    backend: PluginSection = PluginSection("casadi")
    initial_guess: InitialGuessSpec = InitialGuessSpec()
    sweep: dict[str, Any] | None = None
    accuracy: AccuracySpec = AccuracySpec()
    #: [design]: morphology parameters as decision variables; None: none (climbopt.problem.design)
    design: DesignSpec | None = None

    def to_dict(self) -> dict[str, Any]:
        """The resolved spec as plain data (what summary.json and MLflow record)."""
        d = opt.as_dict(self)
        for sec in ("objective", "transcription", "backend"):
            d[sec] = {"name": d[sec]["name"], **(d[sec]["options"] or {})}
        d["morphology"].update(d["morphology"].pop("options") or {})
        ph = d["phases"]
        d["phases"] = {"name": ph["name"], "segments": ph["segments"], **(ph["options"] or {})}
        if ph["durations"] is not None:  # absent when not held: every earlier spec keeps its hash
            d["phases"]["durations"] = ph["durations"]
        ig = d.pop("initial_guess")
        d["initial_guess"] = {"strategy": ig["strategy"]}
        if ig["from_run"] is not None:
            d["initial_guess"]["from"] = ig["from_run"]
        if d["sweep"] is None:
            del d["sweep"]
        d.pop("design")  # absent without a design question: every earlier spec keeps its hash
        if d["accuracy"]["warm_resolution"] == "default":  # the same: absent at its default
            del d["accuracy"]["warm_resolution"]
        if self.design is not None:
            d["design"] = self.design.to_dict()
        return d

    def hash(self) -> str:
        """A hash of the resolved spec, without the experiment name or sweep (resume key), nor
        the solver's time budget (``backend.options`` TIME_BUDGET: how long a solve may take,
        not what is solved; a point that ran out of it is re-run under a larger one), nor a
        plugin option added later (``climbopt.options.later``) at its default."""
        d = self.to_dict()
        d.pop("experiment", None)
        d.pop("sweep", None)
        for sec in ("objective", "transcription", "backend"):
            for key in opt.later_at_default(getattr(self, sec).options):
                d[sec].pop(key, None)
        solver_opts = d.get("backend", {}).get("options")
        if isinstance(solver_opts, dict):
            for key in TIME_BUDGET:
                solver_opts.pop(key, None)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]

    def segments_per_phase(self, n_phases: int) -> tuple[int, ...]:
        s = self.phases.segments
        return (s,) * n_phases if isinstance(s, int) else tuple(s)


# -- loading -----------------------------------------------------------------------------------
def parse_value(text: str) -> Any:
    """A --set value: a TOML literal (number, string, list, table, bool), else a plain string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict[str, Any], overrides) -> dict[str, Any]:
    """Apply ``section.key=value`` overrides (nested keys allowed) to raw spec data."""
    data = copy.deepcopy(data)
    for item in overrides or ():
        if "=" not in item:
            raise SpecError("--set", f"expected section.key=value, got {item!r}")
        path, text = item.split("=", 1)
        keys = [k.strip() for k in path.strip().split(".")]
        if len(keys) < 2 or not all(keys):
            raise SpecError("--set", f"expected section.key=value, got {item!r}")
        if keys[0] not in SECTIONS:
            raise SpecError(f"--set {path}", f"unknown section {keys[0]!r}; sections: "
                            f"{', '.join(SECTIONS)}")
        node = data
        for k in keys[:-1]:
            nxt = node.setdefault(k, {})
            if not isinstance(nxt, dict):
                raise SpecError(f"--set {path}", f"{k!r} is not a table")
            node = nxt
        node[keys[-1]] = parse_value(text.strip())
    return data


def read_toml(path) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise SpecError("spec", f"no spec file at {str(p)!r}")
    try:
        return tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError("spec", f"malformed TOML in {str(p)!r}: {exc}") from None


def _table(data: dict, key: str) -> dict:
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise SpecError(key, f"must be a table ([{key}]); got {v!r}")
    return dict(v)


def _plugin_section(data: dict, key: str, kind: str, default: str):
    t = _table(data, key)
    cls = _lookup(kind, t.pop("name", default), f"{key}.name")
    name = cls.name
    options = opt.build(cls.Options, t, key)
    return name, cls, options


MORPHOLOGY_KEYS = ("name", "params", "pose", "damped")


def _morphology_options(cls: type, table: dict) -> Any:
    """The morphology plugin's options from the [morphology] keys besides name, params, pose."""
    import dataclasses

    fields = [f.name for f in dataclasses.fields(cls.Options) if f.init]
    for key in table:
        if key not in fields:
            raise SpecError(f"morphology.{key}", "unknown key; allowed here: "
                            f"{', '.join([*MORPHOLOGY_KEYS, *sorted(fields)])}")
    return opt.build(cls.Options, table, "morphology")


def _lookup(kind: str, name: Any, field: str) -> type:
    from climbopt.plugin.registry import registry

    if not isinstance(name, str):
        raise SpecError(field, f"must be a string; got {name!r}")
    try:
        return registry().get(kind, name)
    except SpecError as exc:
        raise SpecError(field, exc.message) from None


def parse(data: dict[str, Any], base_dir: Path | None = None) -> Spec:
    """Check raw spec data against the schema into a Spec; every error names its field.

    What needs the plugins' objects (the morphology's derived model, the phase sequence's
    phases, the pairing of transcription and backend) is checked by
    :func:`climbopt.problem.resolve.resolve`, which :func:`climbopt.problem.resolve.validate`
    runs after this."""
    if not isinstance(data, dict):
        raise SpecError("spec", "must be a TOML document of tables")
    for key in data:
        if key not in SECTIONS:
            raise SpecError(key, f"unknown section; sections: {', '.join(SECTIONS)}")
    _check_finite(data)  # before the types: NaN is a number of the right type
    data = _apply_mesh(data)
    exp = opt.build(ExperimentSpec, _table(data, "experiment"), "experiment")
    check_experiment_name(exp.name)
    task = opt.build(TaskSpec, _table(data, "task"), "task")
    lim_t = _table(data, "limits")
    if lim_t.get("power_limit") == "total":  # the issue text's name for "shared"
        lim_t["power_limit"] = "shared"
    limits = opt.build(LimitsSpec, lim_t, "limits")

    mt = _table(data, "morphology")
    own = {k: mt.pop(k) for k in MORPHOLOGY_KEYS if k in mt}
    if isinstance(own.get("pose"), dict):
        own["pose"] = opt.check_value(own["pose"], dict[str, float], "morphology.pose")
    morph_spec = opt.build(MorphologySpec, own, "morphology")
    mcls = _lookup("morphology", morph_spec.name, "morphology.name")
    morph_spec = replace(morph_spec, options=_morphology_options(mcls, mt))

    pt = _table(data, "phases")
    ph_name = pt.pop("name", "stance-flight-stance")
    segments = pt.pop("segments", 10)
    durations = pt.pop("durations", None)
    pcls = _lookup("phases", ph_name, "phases.name")
    ph_opts = opt.build(pcls.Options, pt, "phases")
    segments = opt.check_value(segments, int | tuple[int, ...], "phases.segments")
    if durations is not None:
        durations = opt.check_value(durations, dict[str, float], "phases.durations")
    phases = PhasesSpec(ph_name, segments, ph_opts, durations)

    o_name, _, o_opts = _plugin_section(data, "objective", "objective", "cot")
    t_name, _, t_opts = _plugin_section(data, "transcription", "transcription", "collocation")
    b_name, _, b_opts = _plugin_section(data, "backend", "backend", "casadi")

    it = _table(data, "initial_guess")
    frm = it.pop("from", None)
    ig = opt.build(InitialGuessSpec, it, "initial_guess")
    if frm is not None:
        if not isinstance(frm, str):
            raise SpecError("initial_guess.from", f"must be a run folder path; got {frm!r}")
        fp = Path(frm)
        if not fp.is_absolute() and base_dir is not None and not fp.exists():
            fp = base_dir / fp
        if not (fp / "solution.npz").is_file():
            raise SpecError("initial_guess.from", f"no solution.npz in {str(fp)!r}")
        ig = replace(ig, from_run=str(fp))

    sweep = data.get("sweep")
    if sweep is not None and not isinstance(sweep, dict):
        raise SpecError("sweep", f"must be a table; got {sweep!r}")
    _check_finite(data)
    accuracy = opt.build(AccuracySpec, _table(data, "accuracy"), "accuracy")
    design = parse_design(data.get("design"), mcls, morph_spec.params, b_name,
                          getattr(b_opts, "solver", None))
    return Spec(exp, morph_spec, task, limits, phases, PluginSection(o_name, o_opts),
                PluginSection(t_name, t_opts), PluginSection(b_name, b_opts), ig, sweep,
                accuracy, design)


#: solver options that bound a solve's time, left out of :meth:`Spec.hash` (IPOPT's names)
TIME_BUDGET = ("max_wall_time", "max_cpu_time")


#: what ``accuracy.mesh = "paper"`` sets, whatever the spec says otherwise: the paper's reading,
#: solved once, uncertified, with the bounds of eq. 17 and the tail's push at the collocation
#: points only and only the foot and the tail tip kept out of the wall (docs/accuracy.md,
#: "Certified and paper-mesh answers"). The torque pieces stay the spec's (the paper: ten).
PAPER_MESH: dict[str, dict[str, Any]] = {
    "accuracy": {"certify": False},
    "limits": {"wall": "contact_points", "piece_starts": False, "piece_ends": False},
}


def _apply_mesh(data: dict[str, Any]) -> dict[str, Any]:
    """Raw data with ``accuracy.mesh = "paper"``'s settings (PAPER_MESH) put in."""
    acc = data.get("accuracy")
    if not (isinstance(acc, dict) and acc.get("mesh") == "paper"):
        return data
    data = copy.deepcopy(data)
    for sec, fields in PAPER_MESH.items():
        table = data.setdefault(sec, {})
        if isinstance(table, dict):  # otherwise reported by the section's own check
            table.update(fields)
    return data


def _check_finite(node, path=""):
    if isinstance(node, float) and not math.isfinite(node):
        raise SpecError(path or "spec", f"must be finite; got {node!r}")
    if isinstance(node, dict):
        for k, v in node.items():
            _check_finite(v, f"{path}.{k}" if path else k)
    if isinstance(node, list):
        for i, v in enumerate(node):
            _check_finite(v, f"{path}[{i}]")
