"""One run: spec -> model -> transcribed -> solved -> verified -> saved -> tracked.

- ``problem``: a spec's plugins resolved and its NLP built and solved;
- ``verify``: re-simulation of a solution (CVODES);
- ``solution``: the solution type and its files;
- ``runner``: the one run path every command uses.

May import everything below it (``climbopt.nlp``, ``climbopt.problem``, ``climbopt.mechanics``,
``climbopt.plugin``) and ``climbopt.tracking``; never ``climbopt.studies`` or the CLI.
"""
