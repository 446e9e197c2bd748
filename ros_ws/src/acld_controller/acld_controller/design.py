"""One entry point for both laws: design, loop modes, design files, the built-in plant, a cache.

Used by the ``design`` command, the controller node and the report. Everything returned is
plain data (a :class:`ControllerDesign` with a JSON-ready ``summary``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from acld_controller.controller_file import ControllerFile, read_controller, write_controller
from acld_controller.errors import ControllerFileError, DesignError
from acld_controller.hinf import HinfDesign, HinfWeights, design_hinf, weights_from_mapping
from acld_controller.loop import close_loop, design_delay, sampled_design_plant
from acld_controller.pd import PdDesign, PdOptions, design_pd, options_from_mapping
from acld_core.blas import one_blas_thread
from acld_core.contract import DESIGN_TEMPERATURE_C, LAWS, SAMPLE_PERIOD_S
from acld_core.linsys import (
    Matrices,
    Mode,
    PlantModel,
    continuous_poles,
    is_mode_pole,
    pole_mode,
    sampled_poles_to_s,
)
from acld_core.safe_files import read_plain_yaml
from acld_plant.beam import beam_model

#: Bumped whenever a change of the design code changes its results (invalidates caches).
DESIGN_VERSION = 2
#: Designs shipped with the package for the node's default models (same names as the cache).
PACKAGED_DESIGNS = Path(__file__).resolve().parent / "data"
#: Structural modes are reported up to this frequency, Hz, and below this damping ratio.
REPORT_MAX_HZ = 500.0
REPORT_MAX_DAMPING = 0.5


@dataclass(frozen=True)
class ControllerDesign:
    """A designed law: the controller file to realize and the numbers that describe it.

    ``summary`` holds the contract's JSON keys (law, gamma, full_order, reduced_order,
    open_loop_modes, closed_loop_modes) and more (see :func:`design_controller`).
    """

    law: str
    controller: ControllerFile
    summary: dict[str, Any]
    hinf: HinfDesign | None = None
    pd: PdDesign | None = None


def _modes_json(modes: list[Mode | None]) -> list[dict[str, float] | None]:
    return [
        None
        if m is None
        else {"frequency_hz": float(m.frequency_hz), "damping_ratio": float(m.damping_ratio)}
        for m in modes
    ]


def structural_modes(plant: PlantModel) -> list[Mode]:
    """The plant's modes below REPORT_MAX_HZ with damping below REPORT_MAX_DAMPING."""
    return [
        m for m in plant.modes() if m.frequency_hz <= REPORT_MAX_HZ and m.damping_ratio < REPORT_MAX_DAMPING
    ]


def loop_modes(
    plant: PlantModel, K: Matrices, dt: float = SAMPLE_PERIOD_S, actuation_delay_s: float | None = None
) -> tuple[list[Mode], list[Mode | None]]:
    """Open-loop structural modes and, for each, the closed-loop mode the tip response shows.

    The loop is the sampled one (ZOH plant with the voltage acting ``actuation_delay_s`` after
    each sample, default :func:`~acld_controller.loop.design_delay`; discrete law ``K``). Each
    closed-loop pole is mapped to the s-plane on the alias branch of the open-loop pole nearest to it. For an
    open-loop mode at f, the closed-loop poles between 0.6 f and 1.6 f compete and the one
    that contributes the highest resonant peak to the speaker-to-tip response (largest
    |residue| / (1 - |z|)) is reported: when the controller adds a pole of its own next to the
    mode, the reported one is the one that dominates the beam's motion.
    """
    open_modes = structural_modes(plant)
    loop = close_loop(sampled_design_plant(plant, dt, actuation_delay_s), K)
    eigenvalues, right = np.linalg.eig(loop.A)
    left = np.linalg.inv(right)
    residues = np.abs((loop.C[[0]] @ right)[0] * (left @ loop.B[:, [0]])[:, 0])
    s_poles = sampled_poles_to_s(eigenvalues, dt, continuous_poles(plant.A, plant.dt))
    peak = residues / np.maximum(1.0 - np.abs(eigenvalues), 1e-12)
    closed: list[Mode | None] = []
    for mode in open_modes:
        w = 2 * math.pi * mode.frequency_hz
        band = [
            i
            for i, s in enumerate(s_poles)
            if np.isfinite(s) and is_mode_pole(s) and 0.6 * w <= abs(s) <= 1.6 * w
        ]
        if not band:
            closed.append(None)
            continue
        best = max(band, key=lambda i: peak[i])
        closed.append(pole_mode(s_poles[best]))
    return open_modes, closed


@one_blas_thread
def design_controller(
    plant: PlantModel,
    law: str = "hinf",
    hinf_weights: HinfWeights | None = None,
    pd_options: PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    actuation_delay_s: float | None = None,
) -> ControllerDesign:
    """Design ``law`` (hinf or pd) for ``plant`` and describe the sampled closed loop.

    The design plant, the synthesis or tuning and every check use the plant sampled with the
    voltage acting ``actuation_delay_s`` (s) after each sample (default
    :func:`~acld_controller.loop.design_delay`; 0: the plain ZOH of earlier designs, bit for
    bit); the summary records it as ``actuation_delay_s``.

    Returns a ControllerDesign whose summary has ``law``, ``gamma`` (None for PD),
    ``full_order``, ``reduced_order``, ``open_loop_modes``, ``closed_loop_modes`` (lists of
    ``{frequency_hz, damping_ratio}``), ``stable`` (the realized law stabilizes the full-order
    sampled plant), ``design_time_s`` and the law's own numbers.

    Raises
    ------
    UnreachableDampingError
        A PD damping target that no stable PD of the rule reaches
        (:class:`~acld_controller.pd.UnreachableDampingError`: the highest damping reached).
    DesignError
        Bad plant, law or options.
    """
    if law not in LAWS:
        raise DesignError(f"law must be one of {list(LAWS)}, got {law!r}")
    delay = design_delay(plant, actuation_delay_s)
    start = time.perf_counter()
    hinf = pd = None
    if law == "hinf":
        hinf = design_hinf(plant, hinf_weights, dt, delay)
        K = hinf.controller
        extra = {
            "gamma": hinf.gamma,
            "gamma_optimal": hinf.gamma_optimal,
            "gamma_full_plant": hinf.gamma_full_plant,
            "gamma_reduced": hinf.gamma_reduced,
            "gamma_change_percent": 100.0 * (hinf.gamma_reduced / hinf.gamma_full_plant - 1.0),
            "reduced_stabilizes": hinf.reduced_stabilizes,
            "design_plant_truncation_bound": hinf.truncation_bound,
            "full_order": hinf.full_order,
            "reduced_order": hinf.reduced_order,
            "design_plant_order": hinf.design_plant_order,
            "target_hz": hinf.prewarp_hz,
            "weights": hinf.weights.as_dict(),
            "w1_selection": [[g, ok] for g, ok in hinf.history],
        }
    else:
        pd = design_pd(plant, pd_options, dt, delay)
        K = pd.controller
        extra = {
            "gamma": None,
            "full_order": 1,
            "reduced_order": 1,
            "kp": pd.kp,
            "kd": pd.kd,
            "tau_s": pd.tau,
            "target_hz": pd.target_hz,
            "damping_target": pd.damping_target,
            "options": pd.options.as_dict(),
        }
    elapsed = time.perf_counter() - start
    open_modes, closed_modes = loop_modes(plant, K, dt, delay)
    stable = close_loop(sampled_design_plant(plant, dt, delay), K).stable
    summary = {
        "law": law,
        **extra,
        "open_loop_modes": _modes_json(open_modes),
        "closed_loop_modes": _modes_json(closed_modes),
        "stable": bool(stable),
        "dt": dt,
        "actuation_delay_s": delay,
        "design_time_s": elapsed,
        "plant": {"n_states": plant.n_states, "dt": plant.dt, **_plain_meta(plant.meta)},
    }
    meta = {"design": summary, "design_version": DESIGN_VERSION}
    controller = ControllerFile(law=law, A=K[0], B=K[1], C=K[2], D=K[3], dt=dt, meta=meta)
    return ControllerDesign(law=law, controller=controller, summary=summary, hinf=hinf, pd=pd)


def _plain_meta(meta: dict[str, Any]) -> dict[str, Any]:
    keep = {}
    for key in ("source", "treatment", "temperature_c", "stack", "n_elements"):
        if key in meta and isinstance(meta[key], (str, int, float)):
            keep[key] = meta[key]
    return keep


# --------------------------------------------------------------------------- design files


def read_design_file(path: str | Path) -> tuple[HinfWeights, PdOptions]:
    """Read a design file: YAML with optional mappings ``hinf`` (weights) and ``pd`` (options)."""
    path = Path(path)
    # Regular files only, size-limited, plain YAML (no aliases): one line naming the cause.
    document = read_plain_yaml(path, "design file", error=DesignError) or {}
    if not isinstance(document, dict) or set(document) - set(LAWS):
        raise DesignError(f"design file {path} must be a mapping with keys 'hinf' and/or 'pd'")
    try:
        return weights_from_mapping(document.get("hinf")), options_from_mapping(document.get("pd"))
    except (DesignError, TypeError) as err:
        raise DesignError(f"design file {path}: {err}") from err


# --------------------------------------------------------------------------- built-in plant


def built_in_plant(
    treatment: str = "acld", temperature_c: float = DESIGN_TEMPERATURE_C, stack: str = "paper"
) -> PlantModel:
    """The beam model of acld_plant (continuous, inputs N and V, output m)."""
    return beam_model(treatment=treatment, temperature_c=temperature_c, stack=stack)


# --------------------------------------------------------------------------- cache


def default_cache_dir() -> Path:
    """``$ACLD_CACHE_DIR``, else ``$XDG_CACHE_HOME/acld_controller``, else ``~/.cache/acld_controller``."""
    if os.environ.get("ACLD_CACHE_DIR"):
        return Path(os.environ["ACLD_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "acld_controller"


#: Relative resolution of the plant matrices in a design key (of each matrix's largest entry).
#: The bits of a model built on another machine differ far below it (BLAS sums in another
#: order: the shipped designs' plants, built elsewhere, missed their keys here by the last
#: bits), while plants that agree to it have designs that agree far inside any tolerance of
#: the design itself.
KEY_RESOLUTION = 1e-7


def _key_bytes(matrix: np.ndarray) -> bytes:
    """``matrix`` (any shape) quantized at :data:`KEY_RESOLUTION` of its largest entry."""
    matrix = np.asarray(matrix, dtype=float)
    scale = float(np.max(np.abs(matrix))) if matrix.size else 0.0
    if scale == 0.0:
        return str(matrix.shape).encode()
    steps = np.rint(matrix / (scale * KEY_RESOLUTION)).astype(np.int64)
    return f"{matrix.shape}{scale:.6e}".encode() + steps.tobytes()


def design_key(plant: PlantModel, law: str, options: Any, dt: float, actuation_delay_s: float = 0.0) -> str:
    """Content hash of everything a design depends on (plant matrices to
    :data:`KEY_RESOLUTION`, law, options, the actuation delay, code). A delay of 0 hashes as
    no delay."""
    digest = hashlib.sha256()
    for matrix in (plant.A, plant.B, plant.C, plant.D):
        digest.update(_key_bytes(matrix))
    payload = {
        "dt_plant": plant.dt,
        "inputs": list(plant.inputs),
        "law": law,
        "options": options.as_dict() if options is not None else None,
        "dt": dt,
        "version": DESIGN_VERSION,
    }
    if actuation_delay_s:
        payload["actuation_delay_s"] = float(actuation_delay_s)
    digest.update(json.dumps(payload, sort_keys=True, default=str).encode())
    return digest.hexdigest()[:32]


@dataclass(frozen=True)
class DesignRequest:
    """What one design is made of: ``design_controller(plant, law, options, dt, actuation_delay_s)``.

    Attributes
    ----------
    plant : PlantModel
        The design model.
    law : str
        ``hinf`` or ``pd``.
    options : HinfWeights or PdOptions or None
        The law's weights or options; None: the defaults.
    dt : float
        The law's sample period, s.
    actuation_delay_s : float or None
        The delay the design assumes, s (None: :func:`~acld_controller.loop.design_delay`'s).
    """

    plant: PlantModel
    law: str
    options: HinfWeights | PdOptions | None = None
    dt: float = SAMPLE_PERIOD_S
    actuation_delay_s: float | None = None

    def __post_init__(self) -> None:
        if self.law == "hinf" and self.options is not None and not isinstance(self.options, HinfWeights):
            raise DesignError("options for hinf must be HinfWeights")
        if self.law == "pd" and self.options is not None and not isinstance(self.options, PdOptions):
            raise DesignError("options for pd must be PdOptions")

    @property
    def file_name(self) -> str:
        """``LAW-KEY.yaml``, KEY the :func:`design_key`: the name of its file in the package's
        ``data`` directory and in the design cache."""
        delay = design_delay(self.plant, self.actuation_delay_s)
        return f"{self.law}-{design_key(self.plant, self.law, self.options, self.dt, delay)}.yaml"

    def cache_path(self, cache_dir: str | Path | None = None) -> Path:
        """Its file in the design cache ``cache_dir`` (default :func:`default_cache_dir`)."""
        return (Path(cache_dir) if cache_dir is not None else default_cache_dir()) / self.file_name

    def design(self) -> ControllerDesign:
        """:func:`design_controller` of it."""
        return design_controller(
            self.plant,
            self.law,
            hinf_weights=self.options if isinstance(self.options, HinfWeights) else None,
            pd_options=self.options if isinstance(self.options, PdOptions) else None,
            dt=self.dt,
            actuation_delay_s=self.actuation_delay_s,
        )


@dataclass(frozen=True)
class StoredDesign:
    """A design found on disk (:func:`stored_design`).

    Attributes
    ----------
    controller : ControllerFile
        The law.
    source : str
        ``shipped`` (the package's ``data`` directory) or ``cache`` (the design cache).
    path : Path
        The file.
    """

    controller: ControllerFile
    source: str
    path: Path


def stored_design(request: DesignRequest, cache_dir: str | Path | None = None) -> StoredDesign | None:
    """The stored design of ``request``, or None: it never designs.

    Looked up by its file name (:attr:`DesignRequest.file_name`: the plant's matrices, the law,
    its options, the actuation delay, the design code's version) first among the designs
    shipped in :data:`PACKAGED_DESIGNS`, then in the cache; an unreadable file counts as none.
    """
    cached = request.cache_path(cache_dir)
    for source, path in (("shipped", PACKAGED_DESIGNS / cached.name), ("cache", cached)):
        if path.exists():
            try:
                return StoredDesign(read_controller(path), source, path)
            except ControllerFileError:
                pass
    return None


def cached_design(
    plant: PlantModel,
    law: str,
    options: HinfWeights | PdOptions | None = None,
    dt: float = SAMPLE_PERIOD_S,
    cache_dir: str | Path | None = None,
    actuation_delay_s: float | None = None,
) -> tuple[ControllerFile, bool]:
    """The controller file of ``design_controller(plant, law, ...)``: the stored one
    (:func:`stored_design`), else designed now and written to the cache.

    Returns ``(controller, stored)``, ``stored`` False when this call designed it. An
    unreadable cache entry is rewritten; a cache that cannot be written is not an error.
    """
    request = DesignRequest(plant, law, options, dt, actuation_delay_s)
    stored = stored_design(request, cache_dir)
    if stored is not None:
        return stored.controller, True
    design = request.design()
    try:
        write_controller(request.cache_path(cache_dir), design.controller)
    except OSError:
        pass
    return design.controller, False


# --------------------------------------------------------------------------- the node's designs

#: The ``design`` command's option that writes the controller node's designs into the cache.
NODE_CACHE_OPTION = "--node-cache"


def node_design_command(treatment: str, stack: str, temperature_c: float, actuation_delay_s: float) -> str:
    """The ``design`` command that makes the controller node's built-in designs (both laws,
    default options) for this model and writes them where the node looks for them.

    Numbers are written so that they read back to the same floats (the same plant, the same
    design key)."""
    return " ".join(
        [
            "ros2 run acld_controller design",
            NODE_CACHE_OPTION,
            "--treatment",
            shlex.quote(treatment),
            "--stack",
            shlex.quote(stack),
            "--temperature",
            repr(float(temperature_c)),
            "--actuation-delay-s",
            repr(float(actuation_delay_s)),
        ]
    )


def node_designs(
    treatment: str,
    stack: str,
    temperature_c: float,
    actuation_delay_s: float | None = None,
    dt: float = SAMPLE_PERIOD_S,
    cache_dir: str | Path | None = None,
) -> tuple[PlantModel, dict[str, StoredDesign | None]]:
    """The built-in beam model and, for each law, its stored design with the default options
    (:func:`stored_design`), or None. Never designs: this is what the controller node loads
    at start-up."""
    plant = built_in_plant(treatment, temperature_c, stack)
    return plant, {
        law: stored_design(DesignRequest(plant, law, None, dt, actuation_delay_s), cache_dir) for law in LAWS
    }
