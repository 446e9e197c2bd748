"""``ros2 run acld_bringup experiment [--study temperature]``: the experiment or one of its studies.

The experiment (:mod:`acld_bringup.experiment`) and the temperature map
(:mod:`acld_bringup.temperature_study`, which reuses the experiment's steps) have options of
their own; this entry point only chooses between them, so neither imports the other's command.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from acld_bringup import experiment, temperature_study


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study ``--study`` names, else the experiment; the exit status of either."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--study" in argv:
        return temperature_study.main(argv)
    return experiment.main(argv)


if __name__ == "__main__":
    sys.exit(main())
