"""A node's parameter services that answer every request and never raise.

rclpy 7.1's parameter service converts each request before any callback of the node runs:
``Parameter.from_parameter_msg`` raises ``ValueError`` on a type code outside
``rcl_interfaces/msg/ParameterType`` (``{type: 200}``), and the exception leaves the executor,
which ends the node. :func:`harden_parameter_services` wraps the callbacks of the six
parameter services rclpy created for a node: a malformed parameter is refused with the
reason, any other failure is answered (empty answer, or a refusal for a set) instead of
raised, and :class:`RefusalCounts` counts both for the node's diagnostics
(:class:`acld_ros.topics.DiagnosticsPublisher` adds them to every status).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass

from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, SetParametersResult
from rclpy.node import Node

#: Type codes a ``rcl_interfaces/msg/ParameterValue`` may carry (PARAMETER_NOT_SET to
#: PARAMETER_STRING_ARRAY).
VALID_TYPE_CODES = frozenset(
    value for name, value in vars(ParameterType).items() if name.startswith("PARAMETER_")
)
#: Parameters taken from one set request; the rest are refused, so one request cannot hold the
#: node's executor for long.
MAX_PARAMETERS_PER_REQUEST = 256

_SET = "set_parameters"
_SET_ATOMICALLY = "set_parameters_atomically"
_QUERIES = ("describe_parameters", "get_parameters", "get_parameter_types", "list_parameters")


@dataclass
class RefusalCounts:
    """What a node's parameter services refused since start.

    Attributes
    ----------
    malformed : int
        Parameters (in set requests) that were not valid messages, e.g. an unknown type code.
    refused : int
        Parameters whose set was refused for any reason (malformed ones included).
    failed_requests : int
        Requests whose handling raised (answered with an empty or refusing answer).
    """

    malformed: int = 0
    refused: int = 0
    failed_requests: int = 0

    def as_diagnostics(self) -> dict[str, int]:
        """The counts under the keys /diagnostics shows."""
        return {
            "parameter_sets_refused": self.refused,
            "parameter_sets_malformed": self.malformed,
            "parameter_requests_failed": self.failed_requests,
        }


_COUNTS: weakref.WeakKeyDictionary[Node, RefusalCounts] = weakref.WeakKeyDictionary()


def malformed_reason(parameter: ParameterMsg) -> str | None:
    """Why ``parameter`` cannot be converted to an rclpy Parameter, or None when it can.

    Parameters
    ----------
    parameter : rcl_interfaces.msg.Parameter
        One parameter of a set request, as received.
    """
    code = parameter.value.type
    if code not in VALID_TYPE_CODES:
        valid = ", ".join(str(c) for c in sorted(VALID_TYPE_CODES))
        return f"parameter {parameter.name!r}: type code {code} is not a ParameterType (valid: {valid})"
    return None


def refusal_counts(node: Node) -> RefusalCounts | None:
    """The counts of ``node``'s hardened parameter services, None if they were not hardened."""
    return _COUNTS.get(node)


def harden_parameter_services(node: Node) -> RefusalCounts:
    """Wrap the parameter services' callbacks of ``node`` so that no request can raise.

    Idempotent: a node hardened twice keeps one set of wrappers and one count.

    Returns
    -------
    RefusalCounts
        The node's counts, updated as requests arrive.
    """
    existing = _COUNTS.get(node)
    if existing is not None:
        return existing
    counts = RefusalCounts()
    _COUNTS[node] = counts
    prefix = f"{node.get_name()}/"
    for service in node.services:
        name = service.srv_name.rsplit("/", 1)[-1]
        if not service.srv_name.lstrip("/").endswith(prefix + name):
            continue
        if name == _SET:
            service.callback = _guarded_set(node, service.callback, counts)
        elif name == _SET_ATOMICALLY:
            service.callback = _guarded_set_atomically(node, service.callback, counts)
        elif name in _QUERIES:
            service.callback = _guarded_query(service.callback, counts)
    return counts


def _undeclared_reason(node: Node, parameter: ParameterMsg) -> str | None:
    # rclpy's own message lists no name ("Invalid access to undeclared parameter(s): []").
    if not parameter.name or not node.has_parameter(parameter.name):
        return f"parameter {parameter.name!r} is not declared by {node.get_name()}"
    return None


def _precheck(node: Node, parameter: ParameterMsg, counts: RefusalCounts) -> str | None:
    reason = malformed_reason(parameter)
    if reason is not None:
        counts.malformed += 1
        return reason
    return _undeclared_reason(node, parameter)


def _failure(err: BaseException) -> str:
    return f"request not applied: {type(err).__name__}: {err}"


def _guarded_set(node: Node, callback: Callable, counts: RefusalCounts) -> Callable:
    """SetParameters: each parameter answered on its own, as rclpy does."""

    def handle(request, response):
        for index, parameter in enumerate(request.parameters):
            if index >= MAX_PARAMETERS_PER_REQUEST:
                reason = f"more than {MAX_PARAMETERS_PER_REQUEST} parameters in one request"
                result = SetParametersResult(successful=False, reason=reason)
            elif (reason := _precheck(node, parameter, counts)) is not None:
                result = SetParametersResult(successful=False, reason=reason)
            else:
                one = type(request)(parameters=[parameter])
                try:
                    (result,) = callback(one, type(response)()).results
                except Exception as err:  # a request must never end the node
                    counts.failed_requests += 1
                    result = SetParametersResult(successful=False, reason=_failure(err))
            if not result.successful:
                counts.refused += 1
            response.results.append(result)
        return response

    return handle


def _guarded_set_atomically(node: Node, callback: Callable, counts: RefusalCounts) -> Callable:
    """SetParametersAtomically: one bad parameter refuses the whole request."""

    def handle(request, response):
        reasons = []
        if len(request.parameters) > MAX_PARAMETERS_PER_REQUEST:
            reasons.append(f"more than {MAX_PARAMETERS_PER_REQUEST} parameters in one request")
        else:
            reasons = [r for p in request.parameters if (r := _precheck(node, p, counts)) is not None]
        if not reasons:
            try:
                return callback(request, response)
            except Exception as err:  # a request must never end the node
                counts.failed_requests += 1
                reasons = [_failure(err)]
        counts.refused += len(request.parameters)
        response.result = SetParametersResult(successful=False, reason="; ".join(reasons))
        return response

    return handle


def _guarded_query(callback: Callable, counts: RefusalCounts) -> Callable:
    """Describe, get, get types, list: an answer that cannot be built is an empty answer."""

    def handle(request, response):
        try:
            return callback(request, response)
        except Exception:  # a request must never end the node
            counts.failed_requests += 1
            return type(response)()

    return handle
