"""``acld_identification``: accumulate the signals live (or from a bag being played) and, on
``~/identify`` (std_srvs/srv/Trigger), run OKID + ERA, write the plant file and answer with the
identified modes (JSON in the response message)."""

from __future__ import annotations

import json
import sys

import numpy as np
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from acld_core.contract import PLANT_INPUTS, SIGNALS
from acld_core.signals import decode_vector3_stamped
from acld_identification.errors import AcldIdentificationError
from acld_identification.signals import align
from acld_plant.ros_common import (
    accept,
    guard_parameter_sets,
    int_descriptor,
    refuse,
    run_node,
    string_descriptor,
)


class IdentifierNode(Node):
    def __init__(self):
        super().__init__("acld_identification")
        self.declare_parameter(
            "output", "identified_plant.yaml", string_descriptor("plant file written on ~/identify")
        )
        self.declare_parameter("order", 0, int_descriptor("ERA model order; 0 chooses from the data", 0, 200))
        self.declare_parameter(
            "inputs", ",".join(PLANT_INPUTS), string_descriptor("comma-separated inputs to identify")
        )
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self._stamps: dict[str, list[int]] = {name: [] for name in SIGNALS}
        self._values: dict[str, list[float]] = {name: [] for name in SIGNALS}
        from geometry_msgs.msg import Vector3Stamped

        for name, spec in SIGNALS.items():
            self.create_subscription(
                Vector3Stamped, spec.topic, lambda data, n=name: self._on_sample(n, data), qos, raw=True
            )
        self.create_service(Trigger, "~/identify", self._identify)

    def _on_set(self, parameters):
        for parameter in parameters:
            if parameter.name == "output" and not str(parameter.value).strip():
                return refuse("output must name the plant file to write, got an empty string")
            if parameter.name == "inputs":
                names = [n.strip() for n in str(parameter.value).split(",") if n.strip()]
                unknown = [n for n in names if n not in PLANT_INPUTS]
                if not names or unknown:
                    return refuse(
                        f"inputs must be a comma-separated subset of {list(PLANT_INPUTS)}, "
                        f"got {parameter.value!r}"
                    )
        return accept()

    def _on_sample(self, name: str, data: bytes) -> None:
        decoded = decode_vector3_stamped(data)
        self._stamps[name].append(decoded[0])
        self._values[name].append(decoded[1 + SIGNALS[name].axis_index])

    def _identify(self, request, response):
        from acld_core.formats import write_plant
        from acld_identification import era

        inputs = tuple(n.strip() for n in str(self.get_parameter("inputs").value).split(",") if n.strip())
        order = int(self.get_parameter("order").value) or None
        series = {
            name: (np.asarray(self._stamps[name], dtype=np.int64), np.asarray(self._values[name]))
            for name in SIGNALS
        }
        try:
            data = align(series, inputs=inputs, source="the samples received so far")
            result = era.identify(data, order=order, meta={"source": "era (identifier node)"})
            path = write_plant(self.get_parameter("output").value, result.plant)
        except (AcldIdentificationError, OSError, ValueError) as err:
            response.success = False
            response.message = str(err)
            return response
        response.success = True
        response.message = json.dumps(
            {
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
        )
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(IdentifierNode, args)


if __name__ == "__main__":
    sys.exit(main())
