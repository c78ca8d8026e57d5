"""The problem a spec states, before any transcription.

- ``spec``: the TOML schema, parsed into frozen dataclasses (SI): what the user asked for;
- ``ocp``: the optimal-control problem those numbers describe (phases, transitions, boundary
  poses, the NLP's unit system): what is to be solved, independent of transcription and backend;
- ``resolve``: the spec's plugins instantiated once, with the checks only they can make
  (``validate`` and ``load_spec`` live here: a valid spec is one whose plugins accept it).

``spec`` and ``ocp`` import ``climbopt.errors``, ``climbopt.units``, ``climbopt.options``,
``climbopt.mechanics`` and ``climbopt.plugin.registry`` (to look plugin options up by name);
``resolve`` also imports ``climbopt.plugin.interfaces`` and ``climbopt.nlp.guess`` (the
strategy names). None knows a backend.
"""
