"""The problem a spec states, before any transcription.

- ``spec``: the TOML schema, validated into frozen dataclasses (SI);
- ``ocp``: the optimal-control problem (phases, transitions, boundary poses, units).

May import: ``climbopt.errors``, ``climbopt.units``, ``climbopt.options``, ``climbopt.mechanics``
and ``climbopt.plugin.registry`` (to look plugin options up by name). Knows no NLP or backend.
"""
