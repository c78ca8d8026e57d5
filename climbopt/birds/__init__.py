"""Bird kinematics (paper Sec. II-A and III-A): from tracked video poses of climbing birds to
gait curves (Fig. 3), jump height against jump time with the ballistic limit (Fig. 4, eq. 1-2)
and net forces by inverse dynamics (Sec. II-A-3).

Modules:
    dataset     Table I of the paper and the aggregates it reports (Sec. III-A)
    tracks      the track format (CSV + JSON sidecar), loading, validation, a converter
    kinematics  scaling to SI, jump height/time, ballistic limit, normalisation, averaging,
                Savitzky-Golay differentiation
    forces      ellipsoid mass model and inverse dynamics (net force and torque)
    figures     Fig. 3, Fig. 4, net forces and the Fig. 6 overlay
    stabilise   optional video stabilisation with OpenCV (similarity transform per frame)
    cli         ``climbopt birds TRACK.csv ... --out DIR``

The format and the outputs are documented in docs/birds.md.
"""

from __future__ import annotations

import importlib

_EXPORTS = {"TABLE_I": "dataset", "species_info": "dataset", "Jump": "kinematics",
            "analyse": "kinematics", "average_gait": "kinematics", "Track": "tracks",
            "load_track": "tracks", "load_tracks": "tracks"}
__all__ = list(_EXPORTS)


def __getattr__(name):  # lazy: `import climbopt.birds.cli` (every command) stays light
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"climbopt.birds.{_EXPORTS[name]}"), name)
    raise AttributeError(name)
