"""climbopt's conformance suite, parametrised over every loaded plugin (see conftest.py)."""

from climbopt.testing import *  # noqa: F403
