"""Python control laws as plug-ins: found by name in the entry-point group ``acld_controller.laws``.

A plug-in law is any object with

- ``dt``: its sample period, s (it must equal the node's);
- ``reset()``: back to rest (zero state);
- ``step(y) -> v``: one sample: tip displacement y (m) in, voltage v (V) out;
- optionally ``state()``: its internal state as a sequence of floats (checked for finite
  values after every step, so a state that blows up stops the law before its voltage does).

A package makes one available by naming its class (or any callable returning such an object,
called with ``dt=`` when it takes that keyword, else with no argument) in its entry points::

    entry_points={"acld_controller.laws": ["ppf = acld_law_example.ppf:PositivePositionFeedback"]}

and the controller node then runs it as law ``ppf`` (``ros2 param set /acld_controller
controller ppf``). :class:`PluginLaw` is the runtime's wrapper with the watchdog: a step that
raises, returns something other than a finite number, leaves a non-finite state or takes
longer than its time limit (the sample period) raises :class:`LawFaultError`, and the runtime
(:class:`acld_controller.law.Controller`) stops the law. The time is measured around the call:
the watchdog stops a slow law after its first late answer (that answer is dropped for 0 V); a
law that never returns cannot be interrupted from the same thread.

No rclpy here.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable
from importlib.metadata import EntryPoint, entry_points
from typing import Any

import numpy as np

from acld_controller.errors import AcldControllerError

#: The entry-point group of plug-in laws.
ENTRY_POINT_GROUP = "acld_controller.laws"


class LawFaultError(AcldControllerError, RuntimeError):
    """A plug-in law's step failed: it raised, returned no finite number or was too slow."""


def _entry_points() -> dict[str, EntryPoint]:
    return {point.name: point for point in entry_points(group=ENTRY_POINT_GROUP)}


def installed_plugins() -> tuple[str, ...]:
    """The names of the installed plug-in laws, sorted (nothing is imported)."""
    return tuple(sorted(_entry_points()))


def load_plugin(name: str, dt: float) -> Any | str:
    """An instance of the installed plug-in law ``name`` for sample period ``dt`` (s), or the
    reason it cannot run (one line).

    Importing and constructing it run the plug-in's own code: any exception it raises becomes
    the reason. The object must have ``step`` and ``reset`` and a ``dt`` equal to ``dt``.
    """
    point = _entry_points().get(name)
    if point is None:
        installed = ", ".join(installed_plugins()) or "none"
        return (
            f"no plug-in law named {name!r} is installed (group {ENTRY_POINT_GROUP}; installed: {installed})"
        )
    try:
        factory = point.load()
        law = factory(dt=dt) if _takes_dt(factory) else factory()
    except Exception as err:
        return f"plug-in law {name} ({point.value}) failed to load: {_reason(err)}"
    missing = [attribute for attribute in ("step", "reset") if not callable(getattr(law, attribute, None))]
    if missing:
        return f"plug-in law {name} ({point.value}) has no {' and no '.join(missing)}() method"
    own_dt = getattr(law, "dt", None)
    if isinstance(own_dt, bool) or not isinstance(own_dt, (int, float)) or not math.isfinite(own_dt):
        return f"plug-in law {name} ({point.value}) must have dt, its sample period in s, got {own_dt!r}"
    if abs(float(own_dt) - dt) > 1e-9:
        return f"plug-in law {name} runs at dt = {float(own_dt):g} s, the node at {dt:g} s"
    return law


def plugin_source(name: str) -> str:
    """Where plug-in law ``name`` comes from: ``plug-in module:object``."""
    point = _entry_points().get(name)
    return f"plug-in {point.value}" if point is not None else "plug-in"


def _takes_dt(factory: Callable[..., Any]) -> bool:
    try:
        return "dt" in inspect.signature(factory).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        return False


def _reason(err: BaseException) -> str:
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


class PluginLaw:
    """The runtime wrapper of a plug-in law, with the interface of
    :class:`acld_controller.law.DiscreteLaw` and the watchdog.

    Parameters
    ----------
    name : str
        The law's name (for the messages).
    law : object
        The plug-in (see the module docstring).
    time_limit_s : float
        Longest wall time of one step, s (the sample period).
    clock : callable
        Wall clock in s (:func:`time.perf_counter`; a test passes its own).
    """

    def __init__(
        self,
        name: str,
        law: Any,
        time_limit_s: float,
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.name = name
        self.law = law
        self.time_limit_s = float(time_limit_s)
        self.clock = clock
        self.last_output = 0.0
        #: A fault found outside a step (a reset that raised), reported at the next step.
        self._fault: str | None = None
        self._state = getattr(law, "state", None)
        if not callable(self._state):
            self._state = None

    def output(self, y: float) -> float:
        """The law's voltage for measurement ``y`` (m), V: one call of its ``step``.

        Raises
        ------
        LawFaultError
            The step raised, returned no finite number, left a non-finite state or took longer
            than ``time_limit_s``.
        """
        if self._fault is not None:
            raise LawFaultError(self._fault)
        start = self.clock()
        try:
            value = self.law.step(y)
            state = None if self._state is None else self._state()
        except Exception as err:
            raise LawFaultError(f"step raised {_reason(err)}") from err
        elapsed = self.clock() - start
        if elapsed > self.time_limit_s:
            raise LawFaultError(f"step took {elapsed:.3g} s, longer than the period {self.time_limit_s:g} s")
        try:
            voltage = float(value)
        except (TypeError, ValueError) as err:
            raise LawFaultError(f"step returned {value!r}, not a number") from err
        if not math.isfinite(voltage):
            raise LawFaultError(f"step returned {voltage!r}")
        if state is not None:
            try:
                finite = bool(np.all(np.isfinite(np.asarray(state, dtype=float))))
            except (TypeError, ValueError):
                finite = False
            if not finite:
                raise LawFaultError("state() is not a sequence of finite numbers")
        return voltage

    def update(self, y: float, output: float, applied: float) -> None:
        """Record the sample (the plug-in advanced its own state in ``step``)."""
        self.last_output = output

    @property
    def finite(self) -> bool:
        return math.isfinite(self.last_output)

    def reset(self) -> None:
        """The plug-in's ``reset()`` (a raise is a fault too, reported at its next step)."""
        self.last_output = 0.0
        try:
            self.law.reset()
        except Exception as err:
            self._fault = f"reset raised {_reason(err)}"
