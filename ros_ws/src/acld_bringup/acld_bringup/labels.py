"""Display names of the experiment's laws and treatments, shared by the report, the claims and
the temperature study.

A leaf module (it imports nothing of the package), so that :mod:`acld_bringup.claims`, which
:mod:`acld_bringup.report` imports, and :mod:`acld_bringup.experiment`, which imports the
report, read the same names without an import cycle.
"""

from __future__ import annotations

#: Display name of each law label of a session (``off``, ``pd``, ``pd_eq``, ``pd_effort``,
#: ``hinf``), of a session without controller (``none``) and of the live-swap session (``swap``).
LAW_LABELS = {
    "off": "open loop",
    "pd": "PD (own best)",
    "pd_eq": "PD (H-infinity's damping)",
    "pd_effort": "PD (ACLD H-infinity's damping)",
    "hinf": "H-infinity",
    "none": "no controller",
    "swap": "swap",
}
#: Display name of each treatment of the beam.
TREATMENT_LABELS = {"acld": "ACLD", "acpcld": "AC/PCLD", "pcld": "PCLD", "bare": "bare"}
