"""The NLP: how an OCP becomes decision variables and constraints, and what a solve returns.

- ``assembly``: the multiphase assembly every segment-wise transcription shares;
- ``guess``: the named initial-guess strategies and warm starts;
- ``objective_context``: what an objective sees (quadrature over the interior points);
- ``result``: what a backend's solve returns;
- ``status``: solve statuses and exit codes.

May import: ``climbopt.problem``, ``climbopt.mechanics``, ``climbopt.plugin.interfaces`` and the
foundation modules. Names no backend or solver.
"""
