"""The experiment's own law labels and the display names of its laws and treatments, shared by
the experiment, the report, the claims and the temperature study.

A leaf module (it imports nothing of the package), so that :mod:`acld_bringup.claims`, which
:mod:`acld_bringup.report` imports, and :mod:`acld_bringup.experiment`, which imports the
report, read the same names without an import cycle.
"""

from __future__ import annotations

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
