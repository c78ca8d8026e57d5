"""pluggy hook specifications: one per plugin kind.

A plugin module registered in the ``climbopt`` entry-point group implements any of these with
``@climbopt.hookimpl`` and returns a list of plugin classes.
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("climbopt")
hookimpl = pluggy.HookimplMarker("climbopt")


@hookspec
def climbopt_morphologies() -> list[type]:
    """Morphology classes (climbopt.plugin.interfaces.Morphology)."""


@hookspec
def climbopt_phase_sequences() -> list[type]:
    """PhaseSequence classes."""


@hookspec
def climbopt_objectives() -> list[type]:
    """Objective classes."""


@hookspec
def climbopt_transcriptions() -> list[type]:
    """Transcription classes."""


@hookspec
def climbopt_backends() -> list[type]:
    """Backend classes."""


#: kind name -> hook name
KINDS: dict[str, str] = {
    "morphology": "climbopt_morphologies",
    "phases": "climbopt_phase_sequences",
    "objective": "climbopt_objectives",
    "transcription": "climbopt_transcriptions",
    "backend": "climbopt_backends",
}
