"""Phase sequence ``stance-tailoff-flight-stance``: the tail leaves the wall before the foot.

As the birds do (docs/paper.md, bird kinematics): ``push`` (every contact group: foot pinned, tail
tip sliding), ``tailoff`` (group ``foot`` alone: the tail has lifted off, its tip must clear the
wall), ``flight`` (no contact), ``landing`` (every group, after the plastic impact of eq. 14).

The transitions follow from the change of contacts (climbopt.plugin.interfaces.PhaseSequence): the
tail's contact force vanishes at the end of ``push``, the foot's at the end of ``tailoff``, and
both land at once at the start of ``landing``. It needs a morphology with contact groups
``foot`` and, for the push and landing to differ from the tailoff, at least one more group.
"""

from __future__ import annotations

from climbopt import hookimpl
from climbopt.plugin.interfaces import PhaseDef, PhaseSequence


class StanceTailoffFlightStance(PhaseSequence):
    __doc__ = __doc__
    name = "stance-tailoff-flight-stance"

    def phases(self):
        return (PhaseDef("push", ("all",)), PhaseDef("tailoff", ("foot",)),
                PhaseDef("flight", ()), PhaseDef("landing", ("all",)))


@hookimpl
def climbopt_phase_sequences():
    return [StanceTailoffFlightStance]
