"""Tracking: every run is an MLflow run.

- ``store``: the tracking store (embedded sqlite under runs/ by default, created under a lock),
  runs and their logging;
- ``background``: tracking from forked helpers (a run's logging process, a watcher that ends a
  run KILLED when its owner dies);
- ``ui``: the experiment browser (``climbopt ui``).

May import the foundation modules only (``climbopt.errors``) and each other.
"""
