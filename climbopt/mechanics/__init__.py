"""Mechanics: a morphology's declaration and the equations derived from it, once.

- ``declare``: the declarative building blocks (Param, Body, Joint, Point, Contact, Target,
  Pose, Declaration);
- ``builders``: the common shapes (rods, serial chains, bodies with attachment points) and the
  two-link inverse kinematics;
- ``morphology``: the Morphology interface a plugin implements;
- ``derive``: Euler-Lagrange in CasADi SX (M, f_cg, u, c, J, Jdot qd; eq. A.1-A.8, 4-9);
- ``residuals``: the NLP building blocks derived from those (dynamics, impact, lift-off,
  projection residuals) as CasADi Functions that every backend replays;
- ``cache``: the on-disk cache of derived expressions;
- ``pose``: the start pose solved from the declared contact targets;
- ``model``: a derived morphology bound to numeric parameters (SI).

May import: ``climbopt.errors``, ``climbopt.units``, ``climbopt.options`` and each other. Knows
nothing of specs, NLPs, backends or runs.
"""
