"""Studies: many runs fanned out from one spec, each through the one run path.

- ``sweep_plan``: a ``[sweep]`` table expanded into points and continuation chains;
- ``sweep``: running a planned sweep in parallel, one MLflow parent run;
- ``executor``: the one small executor (loky locally, Dask on a cluster);
- ``multistart``: one spec from several named initial guesses;
- ``compare``: every transcription x backend pair on one spec;
- ``report``: the paper's figures and tables regenerated;
- ``claims``, ``measure``: the paper's reported results as predicates (runs/paper/claims.toml),
  decided on run summaries and sweep tables.

May import ``climbopt.runs`` and everything below it, ``climbopt.tracking`` and
``climbopt.plots``; never the CLI.
"""
