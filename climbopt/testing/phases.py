"""Phase-sequence contracts: consistent contacts and transitions, on every registered morphology.

Transitions follow from the change of contacts (climbopt.plugin.interfaces.PhaseSequence):
constraints released at the end of a phase lift off, constraints added at the start of a phase
land with a plastic impact, and a wall point not held by an x contact must clear the wall (x >= 0).
"""

from __future__ import annotations

import pytest

import climbopt
from climbopt.errors import SpecError
from climbopt.plugin.interfaces import PhaseDef, PhaseSequence
from climbopt.plugin.registry import registry
from climbopt.testing._contract import contract
from climbopt.testing.fixtures import reference, small_spec

HOOK = "climbopt_phase_sequences"


def _phases(name: str) -> list[PhaseDef]:
    cls = registry().get("phases", name)
    assert issubclass(cls, PhaseSequence), \
        f"{cls!r} is not a climbopt.plugin.interfaces.PhaseSequence"
    return list(cls().phases())


@contract(HOOK)
def test_phase_sequence_is_well_formed(phase_sequence_name):
    """Named, non-empty phases with tuples of group names; starts and ends on the wall (the
    stride starts and ends at rest in contact); every transition changes the groups held."""
    phases = _phases(phase_sequence_name)
    assert phases, "a phase sequence needs at least one phase"
    names = [p.name for p in phases]
    assert all(isinstance(n, str) and n for n in names), names
    assert len(set(names)) == len(names), f"phase names must be unique: {names}"
    for p in phases:
        assert isinstance(p, PhaseDef), p
        assert isinstance(p.contacts, tuple), f"{p.name}: contacts must be a tuple"
        assert all(isinstance(g, str) and g for g in p.contacts), p
        assert len(set(p.contacts)) == len(p.contacts), f"{p.name}: repeated group"
        assert "all" not in p.contacts or p.contacts == ("all",), \
            f"{p.name}: 'all' means every group and stands alone"
    assert phases[0].contacts, "the first phase must hold a contact (the start pose is at rest)"
    assert phases[-1].contacts, "the last phase must hold a contact (the stride ends at rest)"
    for a, b in zip(phases, phases[1:]):
        assert set(a.contacts) != set(b.contacts), f"{a.name} -> {b.name} changes no contact"
    assert any(_runs_on(phase_sequence_name, m) for m in climbopt.plugins()["morphology"]), \
        "no registered morphology has the contact groups this sequence names"


def _runs_on(seq: str, morph: str) -> bool:
    groups = climbopt.morphology(morph).contact_groups
    return all(g == "all" or g in groups for p in _phases(seq) for g in p.contacts)


@contract(HOOK)
def test_phase_sequence_transitions(phase_sequence_name, morphology_name):
    """On each morphology: a group it lacks is a validation error naming ``phases.name``;
    otherwise the OCP's phases hold the resolved contacts, ``added`` and ``released`` are the
    change of contacts, the start pose satisfies the first phase's wall contacts, and every
    point that leaves the wall (lift-off of an x contact) must clear it in the next phase."""
    from climbopt.problem.ocp import build_ocp

    phases = _phases(phase_sequence_name)
    if not _runs_on(phase_sequence_name, morphology_name):
        with pytest.raises(SpecError) as exc:
            small_spec(morphology=morphology_name, phases=phase_sequence_name)
        assert exc.value.field == "phases.name"
        return
    spec = small_spec(morphology=morphology_name, phases=phase_sequence_name)
    m = climbopt.morphology(morphology_name)
    ocp = build_ocp(spec, m, phases)
    assert [p.name for p in ocp.phases] == [p.name for p in phases]
    kind = m.sym.contact_kind
    target = {c.name: c.target for c in m.sym.decl.contacts}
    for i, (pd, ph) in enumerate(zip(phases, ocp.phases)):
        groups = tuple(m.contact_groups) if "all" in pd.contacts else pd.contacts
        expected = {c for g in groups for c in m.contact_groups[g]}
        assert set(ph.contacts) == expected, ph.name
        prev = set(ocp.phases[i - 1].contacts) if i else set(ph.contacts)
        nxt = set(ocp.phases[i + 1].contacts) if i + 1 < len(ocp.phases) else set(ph.contacts)
        assert set(ph.added) == set(ph.contacts) - prev, ph.name
        assert set(ph.released) == set(ph.contacts) - nxt, ph.name
        held = {target[c] for c in ph.contacts if kind[c] == "x"}
        assert set(ph.free_wall_points) == set(m.wall_points) - held, ph.name
        if i + 1 < len(ocp.phases):
            for c in ph.released:
                if kind[c] == "x" and target[c] in m.wall_points:
                    assert target[c] in ocp.phases[i + 1].free_wall_points, \
                        f"{target[c]} leaves the wall after {ph.name} but is not kept clear"
    assert not ocp.phases[0].added and not ocp.phases[-1].released
    xs = [c for c in ocp.phases[0].contacts if kind[c] == "x"]
    assert abs(m.constraint_values(ocp.q_start, xs)).max(initial=0.0) < 1e-12
    assert ocp.rest_projector().shape[0] == m.n


@contract(HOOK)
def test_phase_sequence_solves_small_problem(phase_sequence_name):
    """The small problem (climbopt.testing.solve) with this sequence on the reference morphology
    (``tail``, or the first registered one that has its groups): optimal, every lift-off, impact
    and wall-clearance constraint held, re-simulated within tolerance."""
    from climbopt.testing.solve import check_small_solution

    morph = reference("morphology", lambda m: _runs_on(phase_sequence_name, m))
    check_small_solution(reference("transcription"), reference("backend"),
                         phases=phase_sequence_name, morphology=morph)


__all__ = [k for k in list(globals()) if k.startswith("test_")]
