"""Tracking: every run is an MLflow run.

- ``store``: the tracking store (embedded sqlite under runs/ by default), runs and their logging;
- ``ui``: the experiment browser (``climbopt ui``).

May import the foundation modules only (``climbopt.errors``).
"""
