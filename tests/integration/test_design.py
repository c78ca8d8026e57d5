"""Morphology parameters as decision variables ([design]): one solve chooses a tail or a leg
length, checked against a brute-force sweep of the same parameter (docs/design.md, "Design
questions")."""

from __future__ import annotations

import numpy as np
import pytest

from climbopt.console import design_lines
from climbopt.errors import SpecError
from climbopt.nlp.stages import BOUNDARY_KINDS, DESIGN_KINDS
from climbopt.problem.resolve import load_spec
from climbopt.runs.extract import solution_model
from climbopt.runs.problem import Problem
from climbopt.runs.verify import resimulate
from climbopt.tracking.store import numeric_metrics

NOMINAL = "runs/paper/nominal.toml"
# the paper's reading from one guess, 3 torque pieces a phase: about a second a solve
SMALL = ["accuracy.mesh=paper", "initial_guess.strategy=default", "phases.segments=3",
         "task.jump_height=0.04", "backend.options.print_level=0"]
LEG_GRID = [0.0095, 0.0100, 0.0105, 0.0110, 0.0115, 0.0120, 0.0125]  # m, l_leg
TAIL_GRID = [0.02, 0.04, 0.06, 0.08]  # m, l_tail
# Spec.hash() of the run specs (and of the printed nominal climb with SMALL) computed on
# commit a1ad39e, before [design] existed: a spec without a design question must keep it
# (resuming finished studies looks their runs up by it)
HASHES = {"paper/nominal": "88c7881af46c06d5", "damping": "b38f2a23212031ca",
          "jump_height": "55c481835234e9e3", "jump_height_1w": "69ac5de1c794818a",
          "jump_height_undamped": "2edf27e6d37501fe", "mesh": "ae567e9c988c9414",
          "no_tail": "319293d7e4d89f33", "torque2": "060945e19047a869"}
SMALL_HASH = "0ca12734bd3d2265"
TAIL = f"design.params={{l_tail={{min={TAIL_GRID[0]},max={TAIL_GRID[-1]}}}}}"
MASSES = "design.params={m_leg={min=5e-4,max=1.5e-3},m_tail={min=2e-4,max=1e-3}}"


@pytest.mark.parametrize("name", sorted(HASHES))
def test_specs_without_a_design_question_keep_their_hash(name):
    assert load_spec(f"runs/{name}.toml").hash() == HASHES[name]


def test_an_empty_design_table_is_no_design_question():
    assert load_spec(NOMINAL, SMALL).hash() == SMALL_HASH
    empty = load_spec(NOMINAL, SMALL + ["design.params={}"])
    assert empty.design is None and "design" not in empty.to_dict()
    assert empty.hash() == SMALL_HASH
    asked = load_spec(NOMINAL, SMALL + ["design.params={l_tail={min=0.02,max=0.08}}"])
    assert asked.hash() != SMALL_HASH  # a design question is another problem
    assert asked.to_dict()["design"] == {"params": {"l_tail": {"min": 0.02, "max": 0.08}},
                                         "fixed_mass": False}


@pytest.mark.parametrize("sets,field", [
    (["design.params={l_foo={min=0.02,max=0.08}}"], "design.params.l_foo"),
    (["design.params={g={min=9,max=10}}"], "design.params.g"),
    (["design.params={l_tail={min=0.08,max=0.02}}"], "design.params.l_tail.max"),
    (["design.params={l_tail={min=0.04,max=0.04}}"], "design.params.l_tail.max"),
    (["design.params={l_tail={min=0.05,max=0.08}}"], "morphology.params.l_tail"),
    (['design.params={l_tail={min="short",max=0.08}}'], "design.params.l_tail.min"),
    (["design.params={l_tail={min=0.02}}"], "design.params.l_tail"),
    (["design.params={l_tail=0.05}"], "design.params.l_tail"),
    (["design.params={l_tail={min=-0.01,max=0.08}}"], "design.params.l_tail.min"),
    (["design.params={l_tail={min=0.02,max=0.08}}", "design.size=2"], "design.size"),
    (["design.params=[1, 2]"], "design.params"),
    (["design.params={m_leg={min=5e-4,max=2e-3}}", "design.fixed_mass=true"],
     "design.fixed_mass"),
    (["design.params={l_tail={min=0.02,max=0.08}}", 'design.fixed_mass="yes"'],
     "design.fixed_mass"),
    # the start pose needs a reach 2 l_leg of at least |(15, -5)| mm = 15.8 mm
    (["design.params={l_leg={min=0.007,max=0.012}}"], "design.params.l_leg.min"),
    (["design.params={l_tail={min=0.02,max=0.08}}",
      "morphology.pose=[0.015, 0, 0, -0.59, -1.318, -0.384]"], "morphology.pose"),
    (["design.params={l_tail={min=0.02,max=0.08}}", 'backend.solver="fatrop"'], "design"),
    # linear rows between the free parameters
    (["design.constraints=[{terms={l_tail=1.0},max=0.06}]"], "design.constraints"),
    ([TAIL, "design.constraints={terms={l_tail=1.0}}"], "design.constraints"),
    ([TAIL, "design.constraints=[{terms={l_leg=1.0},max=0.06}]"],
     "design.constraints[0].terms.l_leg"),
    ([TAIL, "design.constraints=[{terms={l_tail=0.0},max=0.06}]"],
     "design.constraints[0].terms.l_tail"),
    ([TAIL, "design.constraints=[{terms={},max=0.06}]"], "design.constraints[0].terms"),
    ([TAIL, "design.constraints=[{terms={l_tail=1.0}}]"], "design.constraints[0]"),
    ([TAIL, "design.constraints=[{terms={l_tail=1.0},max=0.06,size=1}]"],
     "design.constraints[0]"),
    ([TAIL, "design.constraints=[{terms={l_tail=1.0},min=0.07,max=0.06}]"],
     "design.constraints[0].max"),
    ([TAIL, "design.constraints=[{terms={l_tail=1.0},max=0.01}]"], "design.constraints[0]"),
    (["design.params={l_tail={min=0.02,max=0.08},m_tail={min=2e-4,max=1e-3}}",
      "design.constraints=[{terms={l_tail=1.0,m_tail=1.0},max=0.06}]"],
     "design.constraints[0].terms"),
])
def test_bad_design_input_names_its_field(sets, field):
    with pytest.raises(SpecError) as ei:
        Problem(load_spec(NOMINAL, SMALL + sets))
    assert ei.value.field == field, ei.value


def _solve(*sets):
    problem = Problem(load_spec(NOMINAL, SMALL + list(sets)))
    return problem, problem.solve()


def test_the_free_leg_length_is_the_sweeps_minimum():
    """l_leg has an interior optimum on this task (a longer leg pushes longer, a heavier and
    longer lever costs more): the free solve lands within the sweep's spacing of the sweep's
    best point, with a CoT no worse, strictly inside its bounds; the NLP with l_leg fixed at
    the chosen value has that CoT too; the re-simulation runs on the chosen leg."""
    sweep = {v: _solve(f"morphology.params.l_leg={v}")[1].summary for v in LEG_GRID}
    ok = {v: s["cot"] for v, s in sweep.items() if s["status"] == "optimal"}
    assert len(ok) == len(LEG_GRID), ok
    best = min(ok, key=ok.get)
    assert LEG_GRID[0] < best < LEG_GRID[-1], ok  # a sweep with an interior minimum
    problem, sol = _solve("morphology.params.l_leg=0.011",
                          f"design.params={{l_leg={{min={LEG_GRID[0]},max={LEG_GRID[-1]}}}}}")
    s = sol.summary
    assert s["status"] == "optimal"
    chosen = s["design"]["l_leg"]
    assert abs(chosen - best) <= LEG_GRID[1] - LEG_GRID[0] + 1e-12, (chosen, ok)
    assert s["cot"] <= ok[best] * (1 + 1e-6), (s["cot"], ok)
    assert LEG_GRID[0] + 1e-4 < chosen < LEG_GRID[-1] - 1e-4
    assert s["design_min"] == {"l_leg": LEG_GRID[0]}
    assert s["design_max"] == {"l_leg": LEG_GRID[-1]}
    assert numeric_metrics(s)["design.l_leg"] == chosen  # what MLflow logs
    assert design_lines(s) == [f"design        l_leg = {chosen:.6g}, chosen in [0.0095, 0.0125]"]
    fixed = _solve(f"morphology.params.l_leg={chosen!r}")[1].summary
    assert fixed["cot"] == pytest.approx(s["cot"], rel=1e-6)
    # the start pose moved with the leg: the first node is the pose solved at the chosen l_leg
    np.testing.assert_allclose(sol.arrays["q"][0], _solve(
        f"morphology.params.l_leg={chosen!r}")[1].arrays["q"][0], atol=1e-7)
    # re-simulated on the chosen leg (as the run does), the landing's impulse is the NLP's
    # (eq. 14 at the nodes); on the spec's leg it is not
    own = resimulate(solution_model(problem.model, s), sol, problem.ocp.phases,
                     samples_per_segment=5, ocp=problem.ocp)
    spec_leg = resimulate(problem.model, sol, problem.ocp.phases, samples_per_segment=5,
                          ocp=problem.ocp)
    assert own["impact_error"] < 1e-9 < 1e-3 < spec_leg["impact_error"], (
        own["impact_error"], spec_leg["impact_error"])
    assert own["resim_error_rad"] < spec_leg["resim_error_rad"]


def test_the_free_tail_length_goes_to_its_bound():
    """On this task the CoT falls with the tail's length over the whole sweep (a longer lever
    pushes with less torque; its mass is a parameter of its own, fixed): the optimum is the
    longest tail allowed, the sweep's best point, at the same CoT."""
    ok = {v: _solve(f"morphology.params.l_tail={v}")[1].summary["cot"] for v in TAIL_GRID}
    assert list(ok.values()) == sorted(ok.values(), reverse=True), ok
    s = _solve(f"design.params={{l_tail={{min={TAIL_GRID[0]},max={TAIL_GRID[-1]}}}}}")[1].summary
    assert s["status"] == "optimal"
    assert s["design"]["l_tail"] == pytest.approx(TAIL_GRID[-1], abs=1e-6)
    assert s["cot"] == pytest.approx(ok[TAIL_GRID[-1]], rel=1e-6)
    assert design_lines(s)[0].endswith("(at its upper bound)")


def test_mass_fractions_under_a_fixed_total_mass():
    """Free leg and tail masses with ``fixed_mass``: the total mass stays the spec's; without
    it the CoT's denominator m0 follows the masses (the objective the NLP minimised equals the
    CoT recomputed at the chosen masses)."""
    sets = ["design.params={m_leg={min=5e-4,max=1.5e-3},m_tail={min=2e-4,max=1e-3}}"]
    base = _solve()[1].summary
    held = _solve(*sets, "design.fixed_mass=true")[1].summary
    assert held["status"] == "optimal"
    d = held["design"]
    assert 2 * d["m_leg"] + d["m_tail"] == pytest.approx(2 * 9.1e-4 + 4.55e-4, rel=1e-7)
    assert held["potential_energy"] == pytest.approx(base["potential_energy"], rel=1e-7)
    assert held["cot"] <= base["cot"]  # the spec's masses are a feasible choice
    free = _solve(*sets)[1].summary
    assert free["status"] == "optimal"
    assert free["potential_energy"] < base["potential_energy"] * (1 - 1e-3)  # lighter
    # (the objective counts the work through the slacks of eq. 17: equal to ~1e-6)
    assert free["objective"] == pytest.approx(free["cot"], rel=1e-5)


def test_a_linear_row_between_masses_is_the_fixed_total_mass():
    """With the body's mass fixed, the row 2 m_leg + m_tail = the spec's sum holds the total
    mass as ``fixed_mass`` does: the same optimum; the row is recorded in the spec."""
    held = _solve(MASSES, "design.fixed_mass=true")[1].summary
    total = 2 * 9.1e-4 + 4.55e-4
    problem, sol = _solve(MASSES, "design.constraints=[{terms={m_leg=2.0,m_tail=1.0},"
                                  f"min={total!r},max={total!r}}}]")
    s = sol.summary
    assert s["status"] == "optimal" and held["status"] == "optimal"
    assert 2 * s["design"]["m_leg"] + s["design"]["m_tail"] == pytest.approx(total, rel=1e-7)
    assert s["cot"] == pytest.approx(held["cot"], rel=1e-5)
    for k in ("m_leg", "m_tail"):
        assert s["design"][k] == pytest.approx(held["design"][k], rel=1e-4)
    assert problem.spec.to_dict()["design"]["constraints"] == [
        {"terms": {"m_leg": 2.0, "m_tail": 1.0}, "min": total, "max": total}]
    rows = [c for c in problem.structure.constraints if c.tag == "design/constraints[0]"]
    assert len(rows) == 1 and rows[0].kind == "design" and rows[0].units == ("kg",)


def test_an_inequality_row_bounds_the_free_tail():
    """The tail's CoT falls with its length up to the box's 80 mm (above): the row
    l_tail <= 60 mm binds instead, and the optimum is the fixed 60 mm tail's."""
    s = _solve(TAIL, "design.constraints=[{terms={l_tail=1.0},max=0.06}]")[1].summary
    fixed = _solve("morphology.params.l_tail=0.06")[1].summary
    assert s["status"] == "optimal"
    assert s["design"]["l_tail"] == pytest.approx(0.06, abs=1e-7)
    assert s["cot"] == pytest.approx(fixed["cot"], rel=1e-6)


def test_what_a_design_question_adds_to_the_nlp():
    """One bounded variable per free parameter (role ``design``, internal units), the start
    pose's residual rows at the first node (free now), the total-mass row with fixed_mass."""
    st = Problem(load_spec(NOMINAL, SMALL)).structure
    plain = {c.kind for c in st.constraints if c.stage is None}
    assert plain == set(BOUNDARY_KINDS) and st.design is None
    problem = Problem(load_spec(NOMINAL, SMALL + [
        "design.params={m_leg={min=5e-4,max=1.5e-3},m_tail={min=2e-4,max=1e-3}}",
        "design.fixed_mass=true"]))
    st = problem.structure
    assert {c.kind for c in st.constraints if c.stage is None} == plain | set(DESIGN_KINDS)
    assert [v.role for v in st.variables].count("design") == 1
    assert st.design.names == ("m_leg", "m_tail") and st.design.units == ("kg", "kg")
    flat = problem.backend.nlp()
    v = next(v for v in st.variables if v.role == "design")
    kg = problem.ocp.f("kg")
    np.testing.assert_allclose(flat.lbx[v.offset:v.offset + 2] * kg, [5e-4, 2e-4])
    np.testing.assert_allclose(flat.ubx[v.offset:v.offset + 2] * kg, [1.5e-3, 1e-3])
    np.testing.assert_allclose(flat.x0[v.offset:v.offset + 2] * kg, [9.1e-4, 4.55e-4])
    q0 = next(v for v in st.variables if v.role == "q")  # the first node's q: not fixed
    assert np.all(flat.lbx[q0.offset:q0.offset + q0.size]
                  < flat.ubx[q0.offset:q0.offset + q0.size])
    rows = next(c for c in st.constraints if c.kind == "start_pose")
    assert rows.units == ("m", "m", "rad", "m", "m", "m")  # body x, y, pitch; foot; tail tip


def test_a_warm_start_across_a_design_question():
    """A fixed-parameter NLP at the chosen value, warm-started from the design run's x (the
    design block dropped), is at its optimum already; and back, the design NLP from the fixed
    run's x."""
    from climbopt.nlp.guess import warm_start_from

    sets = [f"design.params={{l_tail={{min={TAIL_GRID[0]},max={TAIL_GRID[-1]}}}}}"]
    free_problem, free = _solve(*sets)
    chosen = free.summary["design"]["l_tail"]
    fixed_problem = Problem(load_spec(NOMINAL, SMALL + [f"morphology.params.l_tail={chosen!r}"]))
    ws = warm_start_from(free, fixed_problem)
    assert set(ws) == {"x"} and ws["x"].size == free.arrays["nlp_x"].size - 1
    fixed = fixed_problem.solve(warm_start=ws)
    s = fixed.summary
    assert s["cot"] == pytest.approx(free.summary["cot"], rel=1e-6)
    assert s["iterations"] < free.summary["iterations"]
    back = warm_start_from(fixed, free_problem)
    assert set(back) == {"x"} and np.array_equal(back["x"][1:], fixed.arrays["nlp_x"])
    # the fixed run chose nothing: the design variable starts at the spec's value, as cold
    assert back["x"][0] * free_problem.ocp.f("m") == pytest.approx(0.04, rel=1e-12)
