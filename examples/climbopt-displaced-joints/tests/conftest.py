"""Run climbopt's conformance suite on this package's plugins (and the climbopt built-ins the
contracts combine them with). CLIMBOPT_PLUGINS must be set before climbopt.testing is imported."""

import os

os.environ.setdefault("CLIMBOPT_PLUGINS", "displaced_joints,stance_tailoff_flight_stance,"
                      "tail,stance_flight_stance,cot,collocation,casadi")

pytest_plugins = ["climbopt.testing"]
