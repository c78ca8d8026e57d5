"""Test-wide settings (README, "Plugins"): only the built-in plugins (and the in-repo
examples, once they exist) load, so stray plugins in the environment never change results."""

from __future__ import annotations

import os

import matplotlib

BUILTIN_PLUGINS = ("tail,ankle,stance_flight_stance,cot,cot_torque2,collocation,casadi"
                   ",multiple_shooting,pyomo")
# the in-repo example package (pip install -e examples/climbopt-displaced-joints)
BUILTIN_PLUGINS += ",displaced_joints,stance_tailoff_flight_stance"
os.environ["CLIMBOPT_PLUGINS"] = os.environ.get("CLIMBOPT_TEST_PLUGINS", BUILTIN_PLUGINS)
matplotlib.use("Agg")
# compiled block derivatives (casadi backend, codegen = "background") would start the C
# compiler for every new structure the suite builds; tests/integration/test_blocks.py tests
# that path in a scratch cache, everything else uses CasADi's virtual machine
os.environ.setdefault("CLIMBOPT_CODEGEN", "off")
