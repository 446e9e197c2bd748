"""Identification from samples as they arrive: the logic of the ``acld_identification`` node.

The node hands every CDR-serialized ``Vector3Stamped`` it receives on a signal topic to
:meth:`LiveIdentifier.add`; on ``~/identify`` it calls :meth:`LiveIdentifier.identify`, which
aligns what was received (:func:`acld_identification.preprocessing.align`), identifies the plant
(:func:`acld_identification.identify.identify`), writes the plant file and returns the answer. No
rclpy here: the class is tested in-process.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from acld_core.aligned_signals import decode_vector3_stamped
from acld_core.contract import PLANT_INPUTS, SIGNALS
from acld_core.formats import write_plant
from acld_core.parameters import INTEGER, STRING, ParameterSpec, comma_list
from acld_identification.identify import identify
from acld_identification.preprocessing import align

#: The identifier node's parameters.
IDENTIFIER_PARAMETERS = (
    ParameterSpec(
        "output", "identified_plant.yaml", STRING, "plant file written on ~/identify", runtime=True
    ),
    ParameterSpec("order", 0, INTEGER, "ERA model order; 0 chooses from the data", 0, 200, runtime=True),
    ParameterSpec(
        "inputs",
        ",".join(PLANT_INPUTS),
        STRING,
        "comma-separated inputs to identify",
        subset_of=PLANT_INPUTS,
        runtime=True,
    ),
)


def parse_inputs(text: str) -> tuple[str, ...] | str:
    """The inputs named by a comma-separated ``text``, or the reason to refuse it."""
    names = comma_list(text)
    if not names or IDENTIFIER_PARAMETERS[2].check(text):
        return f"inputs must be a comma-separated subset of {list(PLANT_INPUTS)}, got {text!r}"
    return names


class LiveIdentifier:
    """Collects the loop's samples and identifies the plant from them on request."""

    def __init__(self) -> None:
        self._stamps: dict[str, list[int]] = {name: [] for name in SIGNALS}
        self._values: dict[str, list[float]] = {name: [] for name in SIGNALS}

    def add(self, name: str, data: bytes) -> None:
        """Keep one sample of signal ``name`` (a contract signal) from its CDR bytes.

        Raises
        ------
        acld_core.errors.SignalError
            ``data`` is not a Vector3Stamped.
        """
        stamp_ns, *xyz = decode_vector3_stamped(data)
        self._stamps[name].append(stamp_ns)
        self._values[name].append(xyz[SIGNALS[name].axis_index])

    def counts(self) -> dict[str, int]:
        """Samples received so far, per signal."""
        return {name: len(stamps) for name, stamps in self._stamps.items()}

    def identify(self, inputs: Sequence[str], order: int | None, output: str | os.PathLike) -> dict[str, Any]:
        """Identify the plant from the samples so far and write it to ``output``.

        Parameters
        ----------
        inputs : sequence of str
            Inputs to identify (names of the contract's plant inputs).
        order : int or None
            Model order; None chooses it from the data.
        output : path
            Plant file to write (acld-statespace/1).

        Returns
        -------
        dict
            ``plant_file``, ``samples``, ``order``, ``fit_percent`` and ``modes`` (each
            ``frequency_hz``, ``damping_ratio``, ``emac``, ``mpc``).

        Raises
        ------
        ValueError, OSError
            Too little or unusable data (with how much is needed), or the file cannot be written.
        """
        series = {
            name: (np.asarray(self._stamps[name], dtype=np.int64), np.asarray(self._values[name]))
            for name in SIGNALS
        }
        data = align(series, inputs=tuple(inputs), source="the samples received so far")
        result = identify(data, order=order, meta={"source": "era (identifier node)"})
        path = write_plant(Path(output), result.plant)
        return {
            "plant_file": str(path),
            "samples": data.samples,
            "order": result.model.order,
            "fit_percent": float(result.fit_percent[0]),
            "modes": [
                {
                    "frequency_hz": m.frequency_hz,
                    "damping_ratio": m.damping_ratio,
                    "emac": m.emac,
                    "mpc": m.mpc,
                }
                for m in result.model.modes
            ],
        }
