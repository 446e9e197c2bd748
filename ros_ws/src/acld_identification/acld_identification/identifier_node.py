"""``acld_identification``: accumulate the signals live (or from a bag being played) and, on
``~/identify`` (std_srvs/srv/Trigger), identify the plant, write the plant file and answer with
the identified modes (JSON in the response message). The logic is
:class:`acld_identification.live.LiveIdentifier`; this node wires it to topics and a service."""

from __future__ import annotations

import json
import sys
from typing import Any

from geometry_msgs.msg import Vector3Stamped
from rclpy.node import Node
from std_srvs.srv import Trigger

from acld_core.contract import IDENTIFIER_NODE, SIGNALS
from acld_core.lockstep import laser_last
from acld_identification.errors import AcldIdentificationError
from acld_identification.live import IDENTIFIER_PARAMETERS, LiveIdentifier, parse_inputs
from acld_ros.parameters import accept, declare, guard_parameter_sets, refuse
from acld_ros.spin import run_node
from acld_ros.topics import DEEP_READER_QOS


class IdentifierNode(Node):
    def __init__(self, **node_options: Any):
        super().__init__(IDENTIFIER_NODE, **node_options)
        declare(self, IDENTIFIER_PARAMETERS)
        guard_parameter_sets(self)
        self.add_on_set_parameters_callback(self._on_set)
        self._identifier = LiveIdentifier()
        # The laser topic last: rule 1 of the lockstep start (acld_core.lockstep).
        for name, spec in laser_last(SIGNALS.items(), topic_of=lambda item: item[1].topic):
            self.create_subscription(
                Vector3Stamped,
                spec.topic,
                lambda data, n=name: self._identifier.add(n, data),
                DEEP_READER_QOS,
                raw=True,
            )
        self.create_service(Trigger, "~/identify", self._identify)

    def _on_set(self, parameters):
        for parameter in parameters:
            if parameter.name == "output" and not str(parameter.value).strip():
                return refuse("output must name the plant file to write, got an empty string")
            if parameter.name == "inputs":
                parsed = parse_inputs(parameter.value)
                if isinstance(parsed, str):
                    return refuse(parsed)
        return accept()

    def _identify(self, request, response):
        inputs = parse_inputs(self.get_parameter("inputs").value)
        order = int(self.get_parameter("order").value) or None
        try:
            answer = self._identifier.identify(inputs, order, self.get_parameter("output").value)
        except (AcldIdentificationError, OSError, ValueError) as err:
            response.success = False
            response.message = str(err)
            return response
        response.success = True
        response.message = json.dumps(answer)
        return response


def main(args: list[str] | None = None) -> int:
    return run_node(IdentifierNode, args)


if __name__ == "__main__":
    sys.exit(main())
