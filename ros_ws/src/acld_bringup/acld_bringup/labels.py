"""The experiment's own law labels, its session laws, and the display names and styles of its
laws and treatments, shared by the experiment, the report, the claims and the temperature study.

A leaf module (it imports nothing of the package), so that :mod:`acld_bringup.claims`, which
:mod:`acld_bringup.report` imports, and :mod:`acld_bringup.experiment`, which imports the
report, read the same names without an import cycle.
"""

from __future__ import annotations

from typing import NamedTuple

from acld_core.contract import CONTROLLER_OFF

#: Law label of the PD designed to the H-infinity design's first-mode damping (the graph runs
#: it as the controller node's ``pd`` law from its own controller file).
PD_EQUAL = "pd_eq"
#: Law label of the AC/PCLD PD designed to the ACLD H-infinity design's damping (effort).
PD_EFFORT = "pd_effort"
#: Display name of each law label of a session (``off``, ``pd``, ``pd_eq``, ``pd_effort``,
#: ``hinf``), of a session without controller (``none``) and of the live-swap session (``swap``).
LAW_LABELS = {
    "off": "open loop",
    "pd": "PD (own best)",
    PD_EQUAL: "PD (H-infinity's damping)",
    PD_EFFORT: "PD (ACLD H-infinity's damping)",
    "hinf": "H-infinity",
    "none": "no controller",
    "swap": "swap",
}
#: Display name of each treatment of the beam.
TREATMENT_LABELS = {"acld": "ACLD", "acpcld": "AC/PCLD", "pcld": "PCLD", "bare": "bare"}

#: The laws of the experiment's closed-loop sessions and of the temperature study's points, in
#: the order figures and tables show them: open loop, the PD at its own best, the PD at the
#: H-infinity design's damping, H-infinity.
SESSION_LAWS = (CONTROLLER_OFF, "pd", PD_EQUAL, "hinf")
#: The session laws with a controller (the eq 18 margin is theirs).
CONTROLLED_LAWS = tuple(law for law in SESSION_LAWS if law != CONTROLLER_OFF)


class LawStyle(NamedTuple):
    """How a session law is drawn (matplotlib): its colour, its line style (time records,
    spectra, margins) and its marker (points of the temperature map)."""

    color: str
    line: str
    marker: str


#: The style of each session law, the same in every figure.
LAW_STYLES = {
    CONTROLLER_OFF: LawStyle("0.45", "-", "o"),
    "pd": LawStyle("tab:orange", ":", "v"),
    PD_EQUAL: LawStyle("tab:red", "--", "s"),
    "hinf": LawStyle("tab:blue", "-", "D"),
}
