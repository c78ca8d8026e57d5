"""Test-wide settings (CONVENTIONS.md, Plugins): only the built-in plugins (and the in-repo
examples, once they exist) load, so stray plugins in the environment never change results."""

from __future__ import annotations

import os

import matplotlib

BUILTIN_PLUGINS = "tail,stance_flight_stance,cot,collocation,casadi"
os.environ["CLIMBOPT_PLUGINS"] = os.environ.get("CLIMBOPT_TEST_PLUGINS", BUILTIN_PLUGINS)
matplotlib.use("Agg")
