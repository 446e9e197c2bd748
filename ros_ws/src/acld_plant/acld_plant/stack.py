"""Layer stacks of the treated beam: which layers exist, their geometry, materials and piezo constants.

A stack file (YAML, ``format: acld-stack/1``) describes the base beam, the viscoelastic core,
the constraining layer, the optional piezo sensor bonded to the beam under the core, the
optional bottom actuator (needed by the ``acpcld`` treatment) and the rig (the measured bare
beam used for calibration, the speaker position). Two stacks ship with the package:

``paper``
    Tables 1 and 2 of the paper: aluminium 0.813 mm, DYAD-606 0.5 mm, PVDF 28 um layers.
``stiff``
    The same beam and core with a 0.2 mm PZT-5A constraining layer and bottom actuator,
    whose response depends strongly on the core temperature.

Every value is SI: metres, kg/m3, Pa, m/V. A user writes their own file with the same keys
(see the shipped files for commented examples) and passes its path wherever a stack name is
accepted. Numbers may be written as ``28e-6`` (plain YAML reads that as text; it is converted).

Piezo strain actuation follows Crawley and de Luis (1987): a voltage V across a layer of
thickness h induces the free strain d31 V / h. The sign of ``d31_m_per_v`` is the poling:
positive means a positive voltage extends the layer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from acld_core.contract import STACKS
from acld_core.safe_files import load_plain_yaml, read_text
from acld_plant.errors import StackError, ViscoelasticError
from acld_plant.viscoelastic import MATERIALS, FractionalZener

STACK_FORMAT = "acld-stack/1"
#: Speaker force limit of a rig whose stack file does not state one, N (see :class:`Rig`).
DEFAULT_SPEAKER_FORCE_LIMIT_N = 10.0
#: Size limit of a stack file, bytes (the shipped files are about 3 kB).
MAX_STACK_FILE_BYTES = 256 * 1024


@dataclass(frozen=True)
class Layer:
    """An elastic (possibly piezoelectric) layer.

    Attributes
    ----------
    material : str
        Name, for documentation.
    thickness_m : float
        Thickness, m.
    density_kg_m3 : float
        Density, kg/m3.
    youngs_modulus_pa : float
        Young's modulus along the beam, Pa.
    d31_m_per_v : float
        Piezoelectric strain constant, m/V (0 for a non-piezo layer).
    """

    material: str
    thickness_m: float
    density_kg_m3: float
    youngs_modulus_pa: float
    d31_m_per_v: float = 0.0


@dataclass(frozen=True)
class CoreLayer:
    """The viscoelastic core.

    Attributes
    ----------
    material : FractionalZener
        Complex shear modulus model (temperature and frequency dependent).
    thickness_m : float
        Thickness h2, m.
    density_kg_m3 : float
        Density, kg/m3.
    poisson_ratio : float
        Used for the core's own extension and bending, E = 2 (1 + nu) G.
    """

    material: FractionalZener
    thickness_m: float
    density_kg_m3: float
    poisson_ratio: float = 0.5


@dataclass(frozen=True)
class Rig:
    """Measured facts about the test rig used to calibrate the model.

    Attributes
    ----------
    bare_first_mode_hz : float
        First natural frequency of the untreated beam, Hz (calibrates the tip mass).
    bare_damping_ratio : float
        Its damping ratio (calibrates the aluminium's structural damping).
    speaker_position_m : float
        Distance from the clamp at which the speaker force acts, m.
    speaker_force_limit_n : float
        Largest force the rig's speaker can apply at the beam, N (key ``speaker_force_limit_n``,
        optional). The simulated beam clamps larger forces to it and counts them. The shipped
        stacks give no speaker rating, so the default :data:`DEFAULT_SPEAKER_FORCE_LIMIT_N` is
        a bound, not a measurement: twenty times the speaker node's own default limit (0.5 N),
        far above the forces that excite the paper's beam (millinewtons), low enough that no
        finite force can overflow the simulated state. A rig file states its own speaker's.
    """

    bare_first_mode_hz: float
    bare_damping_ratio: float
    speaker_position_m: float
    speaker_force_limit_n: float = DEFAULT_SPEAKER_FORCE_LIMIT_N


@dataclass(frozen=True)
class Stack:
    """A complete beam/treatment description (see the module docstring).

    Attributes
    ----------
    name : str
        Stack name.
    description : str
        Free text.
    length_m, width_m : float
        Beam (and full-length treatment) length and width, m.
    base : Layer
        The base beam.
    core : CoreLayer or None
        The viscoelastic core (None: no treatment possible, only ``bare``).
    constraining : Layer or None
        The constraining layer over the core (the ACLD actuator).
    sensor : Layer or None
        Piezo sensor bonded to the beam under the core (part of the equivalent base layer).
    bottom_actuator : Layer or None
        Piezo actuator bonded under the beam (the AC/PCLD actuator).
    rig : Rig
        Calibration facts.
    origin : str
        Where the stack was read from.
    """

    name: str
    description: str
    length_m: float
    width_m: float
    base: Layer
    core: CoreLayer | None
    constraining: Layer | None
    sensor: Layer | None
    bottom_actuator: Layer | None
    rig: Rig
    origin: str = ""


def load_stack(name_or_path: str | Path | Stack) -> Stack:
    """Load a built-in stack by name (``paper``, ``stiff``) or a stack file by path.

    Parameters
    ----------
    name_or_path : str, Path or Stack
        A built-in name, a path to a YAML stack file, or an already loaded Stack (returned).

    Returns
    -------
    Stack

    Raises
    ------
    StackError
        Unknown name, unreadable file, wrong format, missing key or unphysical value; the
        message names the file, the key, the value and what was expected.
    """
    if isinstance(name_or_path, Stack):
        return name_or_path
    if isinstance(name_or_path, str) and name_or_path in STACKS:
        resource = resources.files("acld_plant").joinpath("data", f"{name_or_path}.yaml")
        text = resource.read_text(encoding="utf-8")
        return stack_from_document(
            _parse(text, f"built-in stack {name_or_path!r}"), f"builtin:{name_or_path}"
        )
    if not isinstance(name_or_path, (str, Path)):
        raise StackError(f"stack must be a name {STACKS} or a file path, got {name_or_path!r}")
    path = Path(name_or_path)
    if not path.exists():
        raise StackError(f"stack {str(name_or_path)!r} is neither a built-in stack {STACKS} nor a file")
    text = read_text(path, "stack file", max_bytes=MAX_STACK_FILE_BYTES, error=StackError)
    return stack_from_document(_parse(text, f"stack file {path}"), str(path))


def stack_from_document(document: Any, origin: str = "<document>") -> Stack:
    """Validate a parsed stack document (a mapping) and build the Stack; see :func:`load_stack`."""
    where = f"stack {origin}"
    if not isinstance(document, dict):
        raise StackError(f"{where} must be a YAML mapping, got {type(document).__name__}")
    if document.get("format") != STACK_FORMAT:
        raise StackError(f"{where}: format is {document.get('format')!r}, expected {STACK_FORMAT!r}")
    _check_keys(
        document,
        where,
        {
            "format",
            "name",
            "description",
            "length_m",
            "width_m",
            "base",
            "core",
            "constraining",
            "sensor",
            "bottom_actuator",
            "rig",
        },
    )
    name = str(_require(document, "name", where))
    length = _number(document, "length_m", where, positive=True)
    width = _number(document, "width_m", where, positive=True)
    base = _layer(_require(document, "base", where), f"{where}: base", piezo=False)
    core = None
    if document.get("core") is not None:
        core = _core(document["core"], f"{where}: core")
    constraining = _optional_layer(document, "constraining", where)
    sensor = _optional_layer(document, "sensor", where)
    bottom = _optional_layer(document, "bottom_actuator", where)
    if (core is None) != (constraining is None):
        raise StackError(f"{where}: core and constraining must both be given or both be null")
    if sensor is not None and core is None:
        raise StackError(f"{where}: a sensor layer needs a core and constraining layer above it")
    rig_doc = _require(document, "rig", where)
    rig_where = f"{where}: rig"
    if not isinstance(rig_doc, dict):
        raise StackError(f"{rig_where} must be a mapping, got {rig_doc!r}")
    _check_keys(
        rig_doc,
        rig_where,
        {"bare_first_mode_hz", "bare_damping_ratio", "speaker_position_m", "speaker_force_limit_n"},
    )
    rig = Rig(
        bare_first_mode_hz=_number(rig_doc, "bare_first_mode_hz", rig_where, positive=True),
        bare_damping_ratio=_number(rig_doc, "bare_damping_ratio", rig_where, minimum=0.0, maximum=0.5),
        speaker_position_m=_number(rig_doc, "speaker_position_m", rig_where, minimum=0.0, maximum=length),
        speaker_force_limit_n=_number(
            rig_doc,
            "speaker_force_limit_n",
            rig_where,
            positive=True,
            maximum=1e4,
            default=DEFAULT_SPEAKER_FORCE_LIMIT_N,
        ),
    )
    return Stack(
        name=name,
        description=str(document.get("description") or "").strip(),
        length_m=length,
        width_m=width,
        base=base,
        core=core,
        constraining=constraining,
        sensor=sensor,
        bottom_actuator=bottom,
        rig=rig,
        origin=origin,
    )


def _parse(text: str, where: str) -> Any:
    return load_plain_yaml(text, where, error=StackError)


def _require(document: dict, key: str, where: str) -> Any:
    if key not in document or document[key] is None:
        raise StackError(f"{where}: missing key {key!r}")
    return document[key]


def _check_keys(document: dict, where: str, allowed: set[str]) -> None:
    unknown = sorted(set(document) - allowed)
    if unknown:
        raise StackError(f"{where}: unknown keys {unknown}; allowed keys are {sorted(allowed)}")


def _number(
    document: dict,
    key: str,
    where: str,
    *,
    positive: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    default: float | None = None,
) -> float:
    if default is not None and document.get(key) is None:
        return default
    raw = _require(document, key, where)
    try:
        if isinstance(raw, bool):
            raise ValueError
        value = float(raw)
    except (TypeError, ValueError) as err:
        raise StackError(f"{where}: {key} must be a number, got {raw!r}") from err
    if not math.isfinite(value):
        raise StackError(f"{where}: {key} must be finite, got {raw!r}")
    if positive and value <= 0:
        raise StackError(f"{where}: {key} must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise StackError(f"{where}: {key} must be >= {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise StackError(f"{where}: {key} must be <= {maximum}, got {value!r}")
    return value


def _layer(document: Any, where: str, *, piezo: bool) -> Layer:
    if not isinstance(document, dict):
        raise StackError(f"{where} must be a mapping of layer properties, got {document!r}")
    _check_keys(
        document, where, {"material", "thickness_m", "density_kg_m3", "youngs_modulus_pa", "d31_m_per_v"}
    )
    d31 = _number(document, "d31_m_per_v", where, default=0.0)
    if abs(d31) > 1e-8:
        raise StackError(f"{where}: d31_m_per_v = {d31} m/V is not physical (|d31| < 1e-8 m/V)")
    return Layer(
        material=str(document.get("material") or "unnamed"),
        thickness_m=_number(document, "thickness_m", where, positive=True, maximum=0.05),
        density_kg_m3=_number(document, "density_kg_m3", where, positive=True, maximum=30000.0),
        youngs_modulus_pa=_number(document, "youngs_modulus_pa", where, positive=True, maximum=1e12),
        d31_m_per_v=d31,
    )


def _optional_layer(document: dict, key: str, where: str) -> Layer | None:
    if document.get(key) is None:
        return None
    return _layer(document[key], f"{where}: {key}", piezo=True)


def _core(document: Any, where: str) -> CoreLayer:
    if not isinstance(document, dict):
        raise StackError(f"{where} must be a mapping, got {document!r}")
    _check_keys(document, where, {"material", "thickness_m", "density_kg_m3", "poisson_ratio"})
    material_doc = _require(document, "material", where)
    if isinstance(material_doc, str):
        if material_doc not in MATERIALS:
            raise StackError(
                f"{where}: material {material_doc!r} is not built in ({sorted(MATERIALS)}); "
                "give a mapping of fractional Zener parameters instead"
            )
        material = MATERIALS[material_doc]
    elif isinstance(material_doc, dict):
        mwhere = f"{where}: material"
        keys = (
            "rubbery_shear_modulus_pa",
            "glassy_shear_modulus_pa",
            "fractional_order",
            "relaxation_time_s",
            "reference_temperature_c",
            "activation_energy_j_mol",
        )
        _check_keys(material_doc, mwhere, {"name", "source", *keys})
        values = {key: _number(material_doc, key, mwhere) for key in keys}
        try:
            material = FractionalZener(
                name=str(material_doc.get("name") or "custom"),
                source=str(material_doc.get("source") or ""),
                **values,
            )
        except ViscoelasticError as err:
            raise StackError(f"{mwhere}: {err}") from err
    else:
        raise StackError(f"{where}: material must be a name or a mapping, got {material_doc!r}")
    return CoreLayer(
        material=material,
        thickness_m=_number(document, "thickness_m", where, positive=True, maximum=0.05),
        density_kg_m3=_number(document, "density_kg_m3", where, positive=True, maximum=30000.0),
        poisson_ratio=_number(document, "poisson_ratio", where, minimum=0.0, maximum=0.5, default=0.5),
    )
