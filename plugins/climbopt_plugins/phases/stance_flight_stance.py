"""Phase sequence ``stance-flight-stance`` (Sec. II-C-3): push (every contact group held: foot
pinned, tail tip sliding), flight (no contact, eq. 7), landing (every group again, after the
plastic impact of eq. 14)."""

from __future__ import annotations

from climbopt import hookimpl
from climbopt.plugin.interfaces import PhaseDef, PhaseSequence


class StanceFlightStance(PhaseSequence):
    __doc__ = __doc__
    name = "stance-flight-stance"

    def phases(self):
        return (PhaseDef("push", ("all",)), PhaseDef("flight", ()),
                PhaseDef("landing", ("all",)))


@hookimpl
def climbopt_phase_sequences():
    return [StanceFlightStance]
