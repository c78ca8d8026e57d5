"""The plugin system: the interfaces plugins implement, the pluggy hook specifications and the
registry that loads plugins through the ``climbopt`` entry-point group.

- ``hookspecs``: one hook per plugin kind (imports nothing of climbopt);
- ``registry``: entry-point discovery, name lookup, load problems (imports ``hookspecs``,
  ``climbopt.errors``);
- ``interfaces``: one abstract class per plugin kind, typed against the core types they
  exchange (imports ``climbopt.mechanics``, ``climbopt.problem``, ``climbopt.nlp``).
"""
