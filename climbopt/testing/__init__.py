"""climbopt's plugin conformance suite, importable by any plugin package.

Every test is parametrised over every registered plugin of its kind (the ``CLIMBOPT_PLUGINS``
selection), so a new plugin is tested by the suite it joins:

- morphologies (climbopt.testing.morphology): M symmetric positive definite, energy conserved in
  free flight without damping or torque, the impact map, derivatives against finite
  differences, the default pose with its contacts on the wall, ..., and the small task solved
  and re-simulated from that pose (climbopt.testing.solve);
- phase sequences (climbopt.testing.phases): consistent contacts and transitions;
- objectives (climbopt.testing.objectives): value and gradient on a known trajectory;
- transcriptions and backends (climbopt.testing.solve): solve a small problem and re-simulate it.

Use it from a plugin package's tests (see docs/plugins.md)::

    # conftest.py: choose the plugins before climbopt.testing is imported
    import os
    os.environ.setdefault("CLIMBOPT_PLUGINS", "all")
    pytest_plugins = ["climbopt.testing"]        # the fixtures (optional with the import below)

    # test_climbopt_conformance.py: the test functions (and fixtures)
    from climbopt.testing import *  # noqa: F401,F403

``CONTRACTS`` maps each hook name of climbopt.plugin.hookspecs to the tests of the plugins it
registers.
"""

from __future__ import annotations

from climbopt.testing import morphology as _morphology
from climbopt.testing import objectives as _objectives
from climbopt.testing import phases as _phases
from climbopt.testing import solve as _solve
from climbopt.testing._contract import CONTRACTS, contract
from climbopt.testing.fixtures import (
    backend_name,
    morphology_model,
    morphology_name,
    objective_name,
    phase_sequence_name,
    transcription_name,
)
from climbopt.testing.morphology import *  # noqa: F403
from climbopt.testing.objectives import *  # noqa: F403
from climbopt.testing.phases import *  # noqa: F403
from climbopt.testing.solve import *  # noqa: F403

FIXTURES = ["morphology_name", "morphology_model", "phase_sequence_name", "objective_name",
            "transcription_name", "backend_name"]
TESTS = [*_morphology.__all__, *_phases.__all__, *_objectives.__all__, *_solve.__all__]

__all__ = ["CONTRACTS", "contract", *FIXTURES, *TESTS]

_ = (backend_name, morphology_model, morphology_name, objective_name, phase_sequence_name,
     transcription_name)
