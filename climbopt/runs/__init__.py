"""One run: spec -> resolved plugins -> OCP -> NLP -> solved -> verified -> saved -> tracked.

- ``problem``: a spec's NLP built on a fresh backend and solved;
- ``extract``: a backend result turned into the run's numbers (SI) and checked constraints;
- ``verify``: re-simulation of a solution (CVODES);
- ``solution``: the solution type and its files;
- ``runner``: the one run path every command uses.

May import everything below it (``climbopt.nlp``, ``climbopt.problem``, ``climbopt.mechanics``,
``climbopt.plugin``), ``climbopt.tracking`` and ``climbopt.plots``; never ``climbopt.studies``
or the CLI.
"""
