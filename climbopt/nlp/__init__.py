"""The NLP: how an OCP becomes decision variables and constraints, and what a solve returns.

- ``stages``: the stage structure, the typed record of the declared NLP that every consumer
  reads (result extraction, guesses, reports, block derivatives, stage-wise solvers);
- ``assembly``: the multiphase assembly every segment-wise transcription shares, which declares
  the NLP through the backend verbs and records its stage structure;
- ``guess``: the named initial-guess strategies and warm starts;
- ``objective_context``: what an objective sees (quadrature over the interior points);
- ``result``: what a backend's solve returns;
- ``status``: solve statuses and exit codes.

May import: ``climbopt.problem.spec`` and ``climbopt.problem.ocp``, ``climbopt.mechanics``,
``climbopt.plugin.interfaces`` (the assembly subclasses Transcription) and the foundation
modules. Names no backend or solver.
"""
