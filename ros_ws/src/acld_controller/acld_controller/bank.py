"""The controller bank: the laws the node can run, their checks, and their swaps at a sample boundary.

No rclpy here: the node hands each laser sample to :meth:`ControllerBank.answer` and publishes
what it returns, and hands each accepted parameter set to :meth:`ControllerBank.post`.

What the bank holds: the built-in designs of both laws (``hinf``, ``pd``) for the design model
(treatment, stack, temperature), the laws of controller files (``controller_files``, a list of
files and directories, and the single ``controller_file``; a file of law ``hinf`` or ``pd``
replaces that built-in design, any other name adds a law), the Python plug-ins selected by name
(:mod:`acld_controller.plugins`), the runtime controller that runs them all in hot standby
(:class:`acld_controller.law.Controller`: saturation, anti-windup, bumpless transfer, the
watchdog of the plug-ins), where each law came from (``sources``), the test impulse and the
counters of refused readings.

Checks. A law may only be installed when it is itself stable and stabilizes the sampled design
plant (:func:`loop_problem`); a file with ``allow_unstable`` may skip the second condition, with
a warning kept in ``warnings``. A plug-in is checked for its interface and period only.
:meth:`ControllerBank.change_for` turns a set of parameter updates into a checked
:class:`Change` or the reason it is refused; its expensive parts (a PD's closed loop, reading
and checking controller files) go through a ``runner`` supplied by the caller, so the node can
run them off the sample path. A :class:`Change` holds only values (matrices, names, numbers),
never a reference to running state, so it can be made in any thread or process and applied
later (a plug-in travels as the fresh instance the check made, not yet running).

Ordering. The running laws change in one place only: at the start of :meth:`answer`, before
sample k is read into any law, every change posted since sample k-1 is applied, whole and in
the order posted. :meth:`post` only queues (a deque append, atomic under the interpreter
lock; it takes no lock and touches no law). So whenever a parameter set is handled (before
sample k, between reading sample k and answering it, from another thread, or from inside the
answer itself), the swap falls on a sample boundary: the answer to each sample is computed by
one law configuration, and the bumpless bound of :mod:`acld_controller.law` holds whatever the
executor does. Answers themselves are serialized by a lock.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from acld_controller.controller_file import SUFFIXES, ControllerFile, read_controller
from acld_controller.design import default_cache_dir, node_design_command, node_designs
from acld_controller.errors import AcldControllerError, ControllerFileError
from acld_controller.law import Controller, InputImpulse, StepResult
from acld_controller.loop import close_loop, design_delay, sampled_design_plant
from acld_controller.pd import PdOptions, pd_wplane
from acld_controller.plugins import installed_plugins, load_plugin, plugin_source
from acld_core.contract import ACTIVE_TREATMENTS, CONTROLLER_OFF, CONTROLLERS, SAMPLE_PERIOD_S
from acld_core.linsys import Matrices, PlantModel
from acld_core.sampling import tustin
from acld_plant.errors import AcldPlantError

#: Largest plausible laser reading, m: the beam is 0.3 m long; a larger value is refused
#: (counted in ``rejected_samples``) instead of driving the laws' states towards overflow.
TIP_READING_LIMIT_M = 1.0
#: Most controller files ``controller_files`` may load (its directories' files included).
MAX_CONTROLLER_FILES = 64

T = TypeVar("T")
#: How the bank runs an expensive check: ``runner(function, *args)`` returns
#: ``function(*args)`` (the node runs it off the sample path; in-process, directly).
Runner = Callable[..., Any]


def run_here(function: Callable[..., T], *args: Any) -> T:
    """The default :data:`Runner`: call ``function(*args)`` in this thread."""
    return function(*args)


def missing_designs_text(
    laws: list[str],
    treatment: str,
    stack: str,
    temperature_c: float,
    actuation_delay_s: float,
    cache_dir: Path,
) -> str:
    """The one line refusing a start with no stored design of ``laws`` for this model: the
    ``design`` command that makes them (:func:`acld_controller.design.node_design_command`)
    and the cache it writes them to, where the node finds them."""
    command = node_design_command(treatment, stack, temperature_c, actuation_delay_s)
    return (
        f"no shipped or cached {' and '.join(laws)} design for {treatment}/{stack} at {temperature_c:g} C "
        f"with a {1e3 * actuation_delay_s:g} ms actuation delay (the node loads designs, it does not "
        f"make them): run `{command}`, which writes both laws to the design cache {cache_dir}, "
        "where the node finds them at its next start"
    )


def loop_problem(sampled_plant: PlantModel, matrices: Matrices, what: str) -> str | None:
    """None when a law is stable and stabilizes the sampled design plant, else the reason.

    Parameters
    ----------
    sampled_plant : PlantModel
        The design plant sampled at the law's period, with the actuation delay
        (:func:`acld_controller.loop.sampled_design_plant`).
    matrices : (A, B, C, D)
        The discrete law, tip displacement (m) in, voltage (V) out.
    what : str
        The law's name in the reason.

    Returns
    -------
    str or None
        The one-line reason the law is refused, or None.
    """
    A = np.asarray(matrices[0])
    if A.size and float(np.max(np.abs(np.linalg.eigvals(A)))) >= 1.0:
        return f"{what} is itself unstable (a pole on or outside the unit circle)"
    if not close_loop(sampled_plant, matrices).stable:
        return f"{what} does not stabilize the design model of the beam"
    return None


@dataclass(frozen=True)
class CheckedLaw:
    """A controller file's law, checked and discretized at the node's period.

    Attributes
    ----------
    controller : ControllerFile
        The discrete law (a continuous file discretized by its method).
    path : str
        The file.
    warning : str or None
        Why it is accepted only because the file sets ``allow_unstable``; None when clean.
    """

    controller: ControllerFile
    path: str
    warning: str | None = None

    @property
    def law(self) -> str:
        return self.controller.law

    @property
    def source(self) -> str:
        return f"file {self.path}"


def check_controller_file(path: str, dt: float, sampled_plant: PlantModel) -> CheckedLaw | str:
    """The validated law of the controller file at ``path``, or the reason it is refused (one line).

    A module-level function of plain arguments, so that the node can run it in a process of
    its own (:mod:`acld_controller.off_path`).

    Parameters
    ----------
    path : str
        The controller file (``.yaml``, ``.npz`` or ``.mat``).
    dt : float
        The node's sample period, s; a discrete file's must match it, a continuous one is
        discretized at it.
    sampled_plant : PlantModel
        The design plant the law must stabilize (:func:`loop_problem`).

    Returns
    -------
    CheckedLaw or str
        The law, or ``controller_file refused: ...``.
    """
    try:
        loaded = read_controller(Path(path))
        try:
            loaded = loaded.discrete(dt)
        except ControllerFileError as err:
            raise ControllerFileError(f"controller file {path}: {err}") from err
        problem = loop_problem(sampled_plant, loaded.matrices, f"controller_file {path}")
    except AcldControllerError as err:
        return f"controller_file refused: {err}"
    except Exception as err:  # a hostile file must never take the node down
        return f"controller_file refused: {path}: {type(err).__name__}: {' '.join(str(err).split())}"
    if problem and loaded.allow_unstable and "itself unstable" not in problem:
        return CheckedLaw(loaded, str(path), f"{problem}; accepted because the file sets allow_unstable")
    if problem:
        return f"controller_file refused: {problem}"
    return CheckedLaw(loaded, str(path))


def controller_file_paths(entries: list[str] | tuple[str, ...]) -> list[str] | str:
    """The files of ``controller_files``: each entry a file, or a directory standing for its
    files with a controller-file suffix (:data:`~acld_controller.controller_file.SUFFIXES`,
    sorted by name, not recursive; blank entries are none, ROS having no typed empty list); or
    the reason the list is refused (one line)."""
    paths: list[str] = []
    for entry in entries:
        if not entry.strip():
            continue
        where = Path(entry)
        if where.is_dir():
            paths += sorted(
                str(item) for item in where.iterdir() if item.suffix.lower() in SUFFIXES and item.is_file()
            )
        else:
            paths.append(entry)
    if len(paths) > MAX_CONTROLLER_FILES:
        return f"controller_files refused: {len(paths)} files, more than the limit of {MAX_CONTROLLER_FILES}"
    return paths


def check_controller_files(
    entries: list[str] | tuple[str, ...], dt: float, sampled_plant: PlantModel
) -> list[CheckedLaw] | str:
    """Every law of ``controller_files`` (:func:`controller_file_paths`) checked by
    :func:`check_controller_file`, or the reason the whole list is refused: the first file
    refused, or two files of one law name. Module-level, for the check process."""
    paths = controller_file_paths(entries)
    if isinstance(paths, str):
        return paths
    laws: list[CheckedLaw] = []
    seen: dict[str, str] = {}
    for path in paths:
        checked = check_controller_file(path, dt, sampled_plant)
        if isinstance(checked, str):
            return checked.replace("controller_file refused", "controller_files refused", 1)
        if checked.law in seen:
            return f"controller_files refused: law {checked.law} is in both {seen[checked.law]} and {path}"
        seen[checked.law] = path
        laws.append(checked)
    return laws


@dataclass(frozen=True)
class Change:
    """A checked change of the bank, applied whole at the next sample boundary.

    Attributes
    ----------
    laws : tuple of (str, (A, B, C, D), str)
        Linear laws to install, in order: name, discrete matrices, source.
    plugins : tuple of (str, object, str)
        Plug-in laws to install: name, the fresh instance, source.
    remove : tuple of str
        Laws to take out (those a new ``controller_files`` no longer holds).
    warnings : tuple of (str, str)
        Laws accepted with a warning (``allow_unstable``): name, the warning.
    bank_files : tuple of str or None
        The law names ``controller_files`` holds after the change; None: unchanged.
    active : str or None
        The law to make active (any loaded name or ``off``); None: unchanged.
    voltage_limit_v : float or None
        New saturation limit, V; None: unchanged.
    impulse : (float, float) or None
        Re-armed test impulse (amplitude m, session time s); None: unchanged.
    """

    laws: tuple[tuple[str, Matrices, str], ...] = ()
    plugins: tuple[tuple[str, Any, str], ...] = ()
    remove: tuple[str, ...] = ()
    warnings: tuple[tuple[str, str], ...] = ()
    bank_files: tuple[str, ...] | None = None
    active: str | None = None
    voltage_limit_v: float | None = None
    impulse: tuple[float, float] | None = None


@dataclass
class Applied:
    """What the last applied change did (for the node's log and diagnostics)."""

    changes: int = 0
    last_mismatch_v: float = 0.0
    log: list[str] = field(default_factory=list)


class ControllerBank:
    """The laws of the node, their checks and the answer to each sample.

    Parameters
    ----------
    plant : PlantModel
        The design model (continuous, or discrete at ``dt``): the laws are checked against
        its zero-order-hold sampling.
    builtin : mapping of str to ControllerFile
        The built-in design of each law (``hinf``, ``pd``).
    active : str
        Initial law (``hinf``, ``pd`` or ``off``).
    voltage_limit_v : float
        Saturation limit, V.
    dt : float
        Sample period, s.
    sources : mapping of str to str, optional
        Where each built-in design came from (``shipped``, ``cache``; default ``shipped``).
    impulse : (float, float)
        Test impulse (amplitude m, session time s; negative time: none).
    actuation_delay_s : float, optional
        Time from a sample's instant to the moment its voltage acts, s, assumed by the checks
        (default :func:`~acld_controller.loop.design_delay`).
    """

    def __init__(
        self,
        plant: PlantModel,
        builtin: Mapping[str, ControllerFile],
        active: str,
        voltage_limit_v: float,
        dt: float = SAMPLE_PERIOD_S,
        sources: Mapping[str, str] | None = None,
        impulse: tuple[float, float] = (0.0, -1.0),
        actuation_delay_s: float | None = None,
    ):
        if active not in CONTROLLERS:
            raise ValueError(f"parameter controller must be one of {list(CONTROLLERS)}, got {active!r}")
        self.dt = float(dt)
        self.plant = plant
        self.actuation_delay_s = design_delay(plant, actuation_delay_s)
        self.sampled_plant = sampled_design_plant(plant, self.dt, self.actuation_delay_s)
        self.builtin = dict(builtin)
        self.builtin_sources = {name: (sources or {}).get(name, "shipped") for name in self.builtin}
        self.sources = dict(self.builtin_sources)
        pd_design = self.builtin["pd"].meta.get("design", {}) if "pd" in self.builtin else {}
        #: The PD design rule's gains (V/m, V s/m), derivative filter (s) and prewarp (Hz).
        self.pd_gains = (float(pd_design.get("kp", 0.0)), float(pd_design.get("kd", 0.0)))
        self.tau_s = float(pd_design.get("tau_s", 1.0 / (PdOptions().filter_ratio * 2 * math.pi * 7.0)))
        self.pd_prewarp_hz = float(pd_design.get("target_hz", 7.0))
        self.controller = Controller(
            {name: design.matrices for name, design in self.builtin.items()},
            active,
            voltage_limit_v,
            dt=self.dt,
        )
        self.impulse = InputImpulse()
        self.impulse.arm(*impulse)
        self.rejected_samples = 0
        self.refused_changes = 0
        self.refused_files = 0
        self.applied = Applied()
        self._first_stamp_ns: int | None = None
        self._posted: deque[Change] = deque()
        self._lock = threading.Lock()
        #: Time :meth:`for_beam` took to build the design model and load both laws, s.
        self.startup_s = 0.0
        # The committed view, kept by the thread that checks and posts changes (the node's
        # parameter thread): every law a change has installed (name -> source), the names
        # ``controller_files`` loaded, and the warnings of laws accepted with allow_unstable.
        self.loaded: dict[str, str] = dict(self.builtin_sources)
        self.bank_files: tuple[str, ...] = ()
        self.warnings: dict[str, str] = {}

    @classmethod
    def for_beam(
        cls,
        treatment: str,
        stack: str,
        temperature_c: float,
        active: str,
        voltage_limit_v: float,
        dt: float = SAMPLE_PERIOD_S,
        impulse: tuple[float, float] = (0.0, -1.0),
        cache_dir: str | Path | None = None,
        actuation_delay_s: float | None = None,
    ) -> ControllerBank:
        """The bank of the built-in beam model, both laws loaded from their stored designs
        (:func:`acld_controller.design.node_designs`: shipped with the package, else in the
        design cache ``cache_dir``, default :func:`~acld_controller.design.default_cache_dir`).

        It never designs: a combination with no stored design is refused with a ValueError whose
        one line names the ``design`` command that makes it (:func:`missing_designs_text`); so
        is a model that cannot be built.
        """
        if active not in CONTROLLERS:
            raise ValueError(f"parameter controller must be one of {list(CONTROLLERS)}, got {active!r}")
        if treatment not in ACTIVE_TREATMENTS:
            raise ValueError(
                f"treatment {treatment} has no actuator: the controller's laws are for "
                f"{' and '.join(ACTIVE_TREATMENTS)}"
            )
        start = time.perf_counter()
        try:
            plant, stored = node_designs(treatment, stack, temperature_c, actuation_delay_s, dt, cache_dir)
            delay = design_delay(plant, actuation_delay_s)
        except (AcldControllerError, AcldPlantError, ValueError, OSError) as err:
            raise ValueError(
                f"cannot build the design model {treatment}/{stack} at {temperature_c} C: {err}"
            ) from err
        missing = [law for law, found in stored.items() if found is None]
        if missing:
            directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
            raise ValueError(missing_designs_text(missing, treatment, stack, temperature_c, delay, directory))
        laws = {law: found.controller for law, found in stored.items() if found is not None}
        sources = {law: found.source for law, found in stored.items() if found is not None}
        bank = cls(plant, laws, active, voltage_limit_v, dt, sources, impulse, actuation_delay_s)
        bank.startup_s = time.perf_counter() - start
        return bank

    # ------------------------------------------------------------------ checks (no running state)
    def pd_matrices(self, kp: float, kd: float) -> Matrices:
        """The discrete PD law for gains ``kp`` (V/m) and ``kd`` (V s/m), the design's filter."""
        return tustin(*pd_wplane(kp, kd, self.tau_s), self.dt, self.pd_prewarp_hz)

    def loop_problem(self, matrices: Matrices, what: str) -> str | None:
        """None when the law is stable and stabilizes the sampled design plant, else the reason."""
        return loop_problem(self.sampled_plant, matrices, what)

    def check_gains(self, kp: float, kd: float) -> Matrices | str:
        """The discrete PD law for ``kp`` (V/m), ``kd`` (V s/m), or the reason it is refused."""
        matrices = self.pd_matrices(kp, kd)
        problem = self.loop_problem(matrices, f"PD with kp = {kp:g} V/m, kd = {kd:g} V s/m")
        return problem if problem else matrices

    def check_file(self, path: str) -> CheckedLaw | str:
        """The validated law of the controller file at ``path``, or the reason it is refused
        (one line); :func:`check_controller_file` for this bank's period and sampled plant."""
        return check_controller_file(path, self.dt, self.sampled_plant)

    def check_files(self, entries: list[str]) -> list[CheckedLaw] | str:
        """:func:`check_controller_files` for this bank's period and sampled plant."""
        return check_controller_files(entries, self.dt, self.sampled_plant)

    def choices(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """What ``controller`` may be set to: the loaded laws and ``off``, and the installed
        plug-ins (loaded at their first selection)."""
        return (*self.loaded, CONTROLLER_OFF), installed_plugins()

    def choices_text(self) -> str:
        """:meth:`choices` in one line (the ``controller`` descriptor's constraints)."""
        loaded, plugins = self.choices()
        return f"one of: {', '.join(loaded)}; installed plug-ins: {', '.join(plugins) or 'none'}"

    def _refuse(self, reason: str, file: bool = False) -> str:
        self.refused_changes += 1
        self.refused_files += int(file)
        return reason

    def change_for(
        self,
        updates: Mapping[str, object],
        current: Mapping[str, object],
        runner: Runner = run_here,
        file_runner: Runner | None = None,
    ) -> Change | str:
        """The checked change for parameter ``updates``, or the reason to refuse all of them.

        Parameters
        ----------
        updates : mapping
            The parameters being set (name to value), already range-checked
            (:meth:`acld_controller.params.ParameterTable.refusal`).
        current : mapping
            The values before the set (``kp``, ``kd``, ``input_impulse_m``, ``input_impulse_at_s``,
            ``controller``).
        runner, file_runner : callable
            How to run :meth:`check_gains` and :meth:`check_file` / :meth:`check_files`
            (``runner(function, *args)``; ``file_runner`` defaults to ``runner``). Their
            results must be plain values.

        Returns
        -------
        Change or str
            The change to :meth:`post`, or the one-line reason.
        """
        laws: list[tuple[str, Matrices, str]] = []
        warnings: list[tuple[str, str]] = []
        names = dict(self.loaded)  # the laws after this change
        remove: list[str] = []
        bank_files: tuple[str, ...] | None = None
        active = str(updates.get("controller", current.get("controller", self.controller.active)))
        if "controller_files" in updates:
            entries = [str(entry) for entry in updates["controller_files"]]  # type: ignore[attr-defined]
            checked = (
                (file_runner or runner)(self.check_files, entries) if any(e.strip() for e in entries) else []
            )
            if not isinstance(checked, list):
                return self._refuse(checked if isinstance(checked, str) else "controller_files refused", True)
            bank_files = tuple(law.law for law in checked)
            for name in self.bank_files:
                if name in bank_files:
                    continue
                if name in self.builtin:
                    laws.append((name, self.builtin[name].matrices, self.builtin_sources[name]))
                    names[name] = self.builtin_sources[name]
                elif name == active:
                    return self._refuse(
                        f"controller_files refused: it no longer holds {name}, the active law; "
                        "swap to another law first"
                    )
                else:
                    remove.append(name)
                    names.pop(name, None)
            for law in checked:
                laws.append((law.law, law.controller.matrices, law.source))
                names[law.law] = law.source
                if law.warning:
                    warnings.append((law.law, law.warning))
        if "controller_file" in updates:
            path = str(updates["controller_file"])
            if path:
                loaded = (file_runner or runner)(self.check_file, path)
                if not isinstance(loaded, CheckedLaw):
                    return self._refuse(
                        loaded if isinstance(loaded, str) else "controller_file refused", True
                    )
                laws.append((loaded.law, loaded.controller.matrices, loaded.source))
                names[loaded.law] = loaded.source
                if loaded.warning:
                    warnings.append((loaded.law, loaded.warning))
            else:
                for name, design in self.builtin.items():
                    laws.append((name, design.matrices, self.builtin_sources[name]))
                    names[name] = self.builtin_sources[name]
        if "kp" in updates or "kd" in updates:
            kp = float(updates.get("kp", current["kp"]))  # type: ignore[arg-type]
            kd = float(updates.get("kd", current["kd"]))  # type: ignore[arg-type]
            matrices = runner(self.check_gains, kp, kd)
            if isinstance(matrices, str):
                return self._refuse(matrices)
            laws.append(("pd", matrices, "parameters"))
            names["pd"] = "parameters"
        plugins: list[tuple[str, Any, str]] = []
        target = updates.get("controller")
        if target is not None:
            target = str(target)
            if target != CONTROLLER_OFF and (target not in names or target in self.controller.stopped):
                if target not in installed_plugins():
                    return self._refuse(self.unknown_law(target, names))
                # A plug-in's first selection, or its reload after the watchdog stopped it.
                law = load_plugin(target, self.dt)
                if isinstance(law, str):
                    return self._refuse(f"controller refused: {law}")
                plugins.append((target, law, plugin_source(target)))
        impulse = None
        if "input_impulse_m" in updates or "input_impulse_at_s" in updates:
            impulse = (
                float(updates.get("input_impulse_m", current["input_impulse_m"])),  # type: ignore[arg-type]
                float(updates.get("input_impulse_at_s", current["input_impulse_at_s"])),  # type: ignore[arg-type]
            )
        limit = updates.get("voltage_limit_v")
        return Change(
            laws=tuple(laws),
            plugins=tuple(plugins),
            remove=tuple(remove),
            warnings=tuple(warnings),
            bank_files=bank_files,
            active=target,
            voltage_limit_v=float(limit) if limit is not None else None,  # type: ignore[arg-type]
            impulse=impulse,
        )

    def unknown_law(self, name: str, loaded: Mapping[str, str] | None = None) -> str:
        """The refusal of an unknown law name (one line)."""
        names = (*(self.loaded if loaded is None else loaded), CONTROLLER_OFF)
        plugins = ", ".join(installed_plugins()) or "none"
        return (
            f"controller must be one of {', '.join(names)} or an installed plug-in law ({plugins}), "
            f"got {name!r}"
        )

    def start_with(
        self,
        kp: float,
        kd: float,
        controller_file: str,
        controller_files: list[str] | tuple[str, ...] = (),
        controller: str | None = None,
    ) -> None:
        """Install the start-up parameters: PD gains other than the design rule's, the laws of
        ``controller_files`` and ``controller_file``, and the law ``controller`` (a loaded law or
        a plug-in); ValueError with the reason when refused. Before the first sample."""
        updates: dict[str, object] = {}
        if (float(kp), float(kd)) != self.pd_gains:
            updates.update(kp=float(kp), kd=float(kd))
        if controller_files:
            updates["controller_files"] = list(controller_files)
        if controller_file:
            updates["controller_file"] = controller_file
        if controller is not None and controller != self.controller.active:
            updates["controller"] = controller
        if not updates:
            return
        change = self.change_for(updates, {"kp": kp, "kd": kd, "controller": controller})
        if isinstance(change, str):
            raise ValueError(change)
        self.post(change)
        with self._lock:
            self._apply_posted()

    # ------------------------------------------------------------------ changes
    def post(self, change: Change) -> None:
        """Queue ``change`` for the next sample boundary (thread-safe; never blocks) and record
        it in the committed view (``loaded``, ``bank_files``, ``warnings``)."""
        for name in change.remove:
            self.loaded.pop(name, None)
            self.warnings.pop(name, None)
        for name, _, source in (*change.laws, *change.plugins):
            self.loaded[name] = source
            self.warnings.pop(name, None)
        self.warnings.update(dict(change.warnings))
        if change.bank_files is not None:
            self.bank_files = change.bank_files
        self._posted.append(change)

    @property
    def pending(self) -> int:
        """Changes posted and not applied yet."""
        return len(self._posted)

    def _apply_posted(self) -> None:
        while self._posted:
            change = self._posted.popleft()
            controller = self.controller
            if change.voltage_limit_v is not None:
                controller.set_voltage_limit(change.voltage_limit_v)
            if change.impulse is not None:
                self.impulse.arm(*change.impulse)
            installs = [(name, matrices, source, False) for name, matrices, source in change.laws]
            installs += [(name, law, source, True) for name, law, source in change.plugins]
            for name, law, source, plugin in installs:
                switches = controller.switches
                if plugin:
                    controller.set_plugin(name, law)
                else:
                    controller.set_law(name, law)
                self.sources[name] = source
                if controller.switches != switches:
                    self.applied.last_mismatch_v = controller.last_switch_mismatch_v
            if change.active is not None and change.active != controller.active:
                self.applied.last_mismatch_v = controller.switch(change.active)
                self.applied.log.append(
                    f"switched to {change.active} (mismatch {self.applied.last_mismatch_v:.4g} V, bumpless)"
                )
            # After the switch: a change may swap away from a law it unloads.
            for name in change.remove:
                if name != controller.active:  # the checks never remove the active law
                    controller.remove_law(name)
                    self.sources.pop(name, None)
            self.applied.changes += 1

    # ------------------------------------------------------------------ samples
    def sample_index(self, stamp_ns: int) -> int:
        """The sample number of a stamp (ns) on the sample grid."""
        return round(stamp_ns / (self.dt * 1e9))

    def answer(self, y: float, stamp_ns: int) -> StepResult | None:
        """The answer to the laser sample ``y`` (m) stamped ``stamp_ns`` (ns), or None.

        Every change posted before this call is applied first (the sample boundary). None for a
        reading that is not finite or beyond :data:`TIP_READING_LIMIT_M` (counted in
        ``rejected_samples``) and for a sample not newer than the last one (counted by the
        controller as out of order).
        """
        with self._lock:
            self._apply_posted()
            if not (math.isfinite(y) and abs(y) <= TIP_READING_LIMIT_M):
                self.rejected_samples += 1
                return None
            if self._first_stamp_ns is None:
                self._first_stamp_ns = stamp_ns
            y += self.impulse.take((stamp_ns - self._first_stamp_ns) * 1e-9 + self.dt)
            return self.controller.step(y, self.sample_index(stamp_ns))
