"""Mechanics: a morphology's declaration and the equations derived from it, once.

- ``declare``: the declarative building blocks (Param, Body, Joint, Point, Contact, Target, Pose,
  Declaration);
- ``builders``: the common shapes (rod, body, elliptic body, chain of rods, pose targets) and
  the two-link inverse kinematics helper;
- ``derive``: the coordinates (base x, y, phi, then the joints) and Euler-Lagrange in CasADi SX
  (M, f_cg, u, c, J, Jdot qd; eq. A.1-A.8, 4-9);
- ``pose``: the start pose solved from declared targets;
- ``residuals``: the NLP building blocks derived from those (dynamics, impact, lift-off,
  projection residuals) as CasADi Functions that every backend replays;
- ``cache``: the on-disk cache of derived expressions;
- ``model``: a derived morphology bound to numeric parameters (SI).

May import: ``climbopt.errors``, ``climbopt.units``, ``climbopt.options`` and each other. Knows
nothing of specs, NLPs, backends or runs.
"""
