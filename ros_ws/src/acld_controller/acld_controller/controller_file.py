"""The controller file (format ``acld-controller/1``): any linear voltage law, in three formats.

A controller file holds one single-input single-output linear voltage law::

    x[k+1] = A x[k] + B y[k]          (discrete, dt > 0)
    x'(t)  = A x(t) + B y(t)          (continuous, dt = 0)
    v      = C x + D y

from the tip displacement y (m) to the control voltage v (V, positive feedback: the voltage
commanded is v itself). ``law`` is its name, any short identifier but ``off`` (``hinf`` and
``pd`` replace the built-in designs of those laws). A continuous law is discretized at the
node's period by ``method``: ``tustin`` (prewarped at ``prewarp_hz`` when given, else the
plain bilinear map) or ``zoh``; a discrete one runs at its own ``dt`` only. ``allow_unstable``
accepts a law whose loop with the design model is unstable (with a warning) instead of
refusing it. ``meta`` is free-form provenance.

Formats, chosen by the suffix:

- ``.yaml`` / ``.yml``: ``format``, ``law``, ``dt``, ``A``, ``B``, ``C``, ``D`` (nested lists),
  optional ``method``, ``prewarp_hz``, ``allow_unstable``, ``meta``;
- ``.npz`` (numpy) and ``.mat`` (MATLAB 5 / 7, what ``save lqg.mat A B C D Ts`` writes after
  ``[A, B, C, D, Ts] = ssdata(K)``): arrays ``A``, ``B``, ``C``, ``D``, the period as ``dt``
  or ``Ts`` (0: continuous), optional strings ``law`` (default: the file name without its
  suffix), ``method``, ``meta`` (JSON) and numbers ``prewarp_hz``, ``allow_unstable``.

:func:`save` writes one from a python-control system, :func:`read_controller` reads one
(sizes checked before any array is made), :meth:`ControllerFile.discrete` gives the law at
the node's period or the reason it cannot run there.
"""

from __future__ import annotations

import io
import json
import math
import re
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io
import yaml

from acld_controller.errors import ControllerFileError
from acld_core.contract import CONTROLLER_FORMAT, CONTROLLER_OFF, LAW_NAME_PATTERN
from acld_core.errors import LinearSystemError
from acld_core.formats import plain_yaml_value, read_format_document
from acld_core.safe_files import expect_mapping, expect_matrix, read_bytes, replace_file
from acld_core.sampling import tustin, zoh_matrices

#: Largest controller order a controller file may hold (the built-in H-infinity designs have a
#: few states; a law of this order still runs well within one 5 ms sample period).
MAX_CONTROLLER_ORDER = 200
#: Size limit of a controller file, bytes (an order-200 law in full precision is about 1 MB).
MAX_CONTROLLER_FILE_BYTES = 2 * 1024 * 1024
#: Size limit of the unpacked arrays of a ``.npz`` file, bytes (a zip may unpack to far more
#: than its own size).
MAX_UNPACKED_BYTES = 4 * MAX_CONTROLLER_FILE_BYTES
#: A law's name (:data:`acld_core.contract.LAW_NAME_PATTERN`).
LAW_NAME = re.compile(LAW_NAME_PATTERN)
#: MATLAB classes a ``.mat`` controller file may hold (full numeric arrays and strings).
MAT_CLASSES = frozenset(
    (
        "double",
        "single",
        "logical",
        "char",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
    )
)
#: Discretization methods of a continuous law.
METHODS = ("tustin", "zoh")
#: Suffixes of the three formats.
YAML_SUFFIXES = (".yaml", ".yml")
SUFFIXES = (*YAML_SUFFIXES, ".npz", ".mat")


def law_name_problem(name: object) -> str | None:
    """None when ``name`` can name a law, else why not (one line)."""
    if not isinstance(name, str) or not LAW_NAME.fullmatch(name):
        return (
            "law must be a name (a letter, then letters, digits, _ - or ., at most 64 characters), "
            f"got {name!r}"
        )
    if name == CONTROLLER_OFF:
        return f"law must not be {CONTROLLER_OFF!r}: that is the zero law"
    return None


@dataclass(frozen=True)
class ControllerFile:
    """A linear voltage law as stored in a controller file.

    Attributes
    ----------
    law : str
        The law's name (:data:`LAW_NAME`; ``hinf`` and ``pd`` replace the built-in designs).
    A, B, C, D : ndarray
        Shapes (n, n), (n, 1), (1, n), (1, 1); B in state per m, C and D in V.
    dt : float
        Sample period, s; 0 for a continuous law.
    meta : dict
        Provenance.
    method : str
        Discretization of a continuous law: ``tustin`` or ``zoh``.
    prewarp_hz : float or None
        Frequency where the Tustin map is exact, Hz; None: the plain bilinear map.
    allow_unstable : bool
        Accept the law when its loop with the design model is unstable (with a warning).
    """

    law: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    meta: dict[str, Any] = field(default_factory=dict)
    method: str = "tustin"
    prewarp_hz: float | None = None
    allow_unstable: bool = False

    def __post_init__(self) -> None:
        problem = law_name_problem(self.law)
        if problem:
            raise ControllerFileError(problem)
        if (
            isinstance(self.dt, bool)
            or not isinstance(self.dt, (int, float))
            or not (math.isfinite(self.dt) and self.dt >= 0)
        ):
            raise ControllerFileError(f"dt must be a sample period in s (0: continuous), got {self.dt!r}")
        if self.method not in METHODS:
            raise ControllerFileError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.prewarp_hz is not None and (
            isinstance(self.prewarp_hz, bool)
            or not isinstance(self.prewarp_hz, (int, float))
            or not (math.isfinite(self.prewarp_hz) and self.prewarp_hz > 0)
        ):
            raise ControllerFileError(
                f"prewarp_hz must be a positive frequency in Hz, got {self.prewarp_hz!r}"
            )
        if not isinstance(self.allow_unstable, (bool, np.bool_)):
            raise ControllerFileError(f"allow_unstable must be true or false, got {self.allow_unstable!r}")
        try:
            A = np.atleast_2d(np.asarray(self.A, dtype=float))
            B = np.atleast_2d(np.asarray(self.B, dtype=float))
            C = np.atleast_2d(np.asarray(self.C, dtype=float))
            D = np.atleast_2d(np.asarray(self.D, dtype=float))
        except (TypeError, ValueError) as err:
            raise ControllerFileError(f"controller matrices must be numeric: {err}") from err
        n = A.shape[0] if A.size else 0
        if A.size == 0:
            A = np.zeros((0, 0))
            B = np.zeros((0, 1))
            C = np.zeros((1, 0))
        if A.ndim != 2 or A.shape != (n, n):
            raise ControllerFileError(f"A must be square, got shape {A.shape}")
        if n > MAX_CONTROLLER_ORDER:
            raise ControllerFileError(
                f"the law has {n} states, more than the limit of {MAX_CONTROLLER_ORDER}"
            )
        if B.shape != (n, 1):
            raise ControllerFileError(
                f"B must have shape {(n, 1)} (one input: tip displacement), got {B.shape}"
            )
        if C.shape != (1, n):
            raise ControllerFileError(f"C must have shape {(1, n)} (one output: voltage), got {C.shape}")
        if D.shape != (1, 1):
            raise ControllerFileError(f"D must have shape (1, 1), got {D.shape}")
        for name, matrix in (("A", A), ("B", B), ("C", C), ("D", D)):
            if not np.all(np.isfinite(matrix)):
                raise ControllerFileError(f"{name} holds NaN or infinite entries")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "allow_unstable", bool(self.allow_unstable))
        if self.prewarp_hz is not None:
            object.__setattr__(self, "prewarp_hz", float(self.prewarp_hz))

    @property
    def order(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def continuous(self) -> bool:
        """True for a continuous law (dt 0)."""
        return self.dt == 0.0

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.A, self.B, self.C, self.D

    @property
    def spectral_radius(self) -> float:
        """Largest pole modulus of a discrete law (< 1: the law itself is stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.order else 0.0

    def discrete(self, dt: float) -> ControllerFile:
        """The law at sample period ``dt`` (s): itself when discrete at ``dt``, a continuous
        law discretized by its ``method``.

        Raises
        ------
        ControllerFileError
            A discrete law of another period, or a Tustin map that cannot be made (prewarp
            frequency at or above Nyquist, a pole where the map is singular); one line.
        """
        if not self.continuous:
            if abs(self.dt - dt) > 1e-9:
                raise ControllerFileError(
                    f"dt = {self.dt:g} s, the node runs at {dt:g} s (a discrete law runs at its own "
                    "period only; save it continuous, dt 0, to have it discretized)"
                )
            return self
        if self.method == "zoh":
            Ad, Bd = zoh_matrices(self.A, self.B, dt)
            matrices = (Ad, Bd, self.C, self.D)
            how: dict[str, Any] = {"method": "zoh"}
        else:
            try:
                if self.prewarp_hz is None:
                    # The plain bilinear map: the prewarped one with c = 2 / dt.
                    matrices = _bilinear(*self.matrices, dt)
                else:
                    matrices = tustin(*self.matrices, dt, self.prewarp_hz)
            except LinearSystemError as err:
                raise ControllerFileError(
                    f"cannot discretize the law by Tustin at dt = {dt:g} s: {err}"
                ) from err
            how = {"method": "tustin", "prewarp_hz": self.prewarp_hz}
        meta = {**self.meta, "discretized": {**how, "dt": dt, "from": "continuous"}}
        return replace(
            self, A=matrices[0], B=matrices[1], C=matrices[2], D=matrices[3], dt=float(dt), meta=meta
        )


def _bilinear(A, B, C, D, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Tustin without prewarping (``s = 2/dt (z - 1)/(z + 1)``), the balanced form of
    :func:`acld_core.sampling.tustin` with ``c = 2 / dt``."""
    n = A.shape[0]
    alpha = dt / 2
    M = np.eye(n) - alpha * A
    if n and abs(np.linalg.det(M)) < 1e-300:
        raise ControllerFileError(
            f"A has a pole at s = {1 / alpha:.6g} 1/s: the Tustin map is singular there"
        )
    Minv = np.linalg.inv(M) if n else M
    return (
        Minv @ (np.eye(n) + alpha * A),
        math.sqrt(2 * alpha) * Minv @ B,
        math.sqrt(2 * alpha) * C @ Minv,
        D + alpha * C @ Minv @ B,
    )


def _options(controller: ControllerFile) -> dict[str, Any]:
    """The optional keys of a file, those that differ from the defaults only."""
    options: dict[str, Any] = {}
    if controller.continuous or controller.method != "tustin":
        options["method"] = controller.method
    if controller.prewarp_hz is not None:
        options["prewarp_hz"] = controller.prewarp_hz
    if controller.allow_unstable:
        options["allow_unstable"] = True
    return options


def write_controller(path: str | Path, controller: ControllerFile) -> Path:
    """Write ``controller`` to ``path`` atomically (a failed write leaves the old file intact),
    in the format of the suffix (:data:`SUFFIXES`; any other suffix is YAML)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        buffer = io.BytesIO()
        np.savez(buffer, **_arrays(controller))
        return replace_file(path, buffer.getvalue())
    if suffix == ".mat":
        buffer = io.BytesIO()
        scipy.io.savemat(buffer, _arrays(controller))
        return replace_file(path, buffer.getvalue())
    document = {
        "format": CONTROLLER_FORMAT,
        "law": controller.law,
        "dt": controller.dt,
        "A": controller.A.tolist(),
        "B": controller.B.tolist(),
        "C": controller.C.tolist(),
        "D": controller.D.tolist(),
        **_options(controller),
        "meta": plain_yaml_value(controller.meta),
    }
    return replace_file(path, yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120))


def _arrays(controller: ControllerFile) -> dict[str, Any]:
    """The arrays of a ``.npz`` or ``.mat`` file (``Ts`` as MATLAB names the period)."""
    arrays: dict[str, Any] = {
        "law": np.array(controller.law),
        "A": controller.A,
        "B": controller.B,
        "C": controller.C,
        "D": controller.D,
        "Ts": np.array(controller.dt),
    }
    for key, value in _options(controller).items():
        arrays[key] = np.array(float(value) if key == "allow_unstable" else value)
    if controller.meta:
        arrays["meta"] = np.array(json.dumps(plain_yaml_value(controller.meta)))
    return arrays


def save(
    system: Any,
    path: str | Path,
    law: str | None = None,
    *,
    method: str = "tustin",
    prewarp_hz: float | None = None,
    allow_unstable: bool = False,
    meta: dict[str, Any] | None = None,
) -> Path:
    """Write a python-control system as a controller file; the format comes from the suffix.

    Parameters
    ----------
    system : control.StateSpace or control.TransferFunction
        The law from the tip displacement (m) to the voltage (V), one input and one output;
        ``system.dt`` 0 (continuous) or the sample period in s.
    path : str or Path
        ``.yaml``, ``.npz`` or ``.mat``.
    law : str, optional
        The law's name (default: the file name without its suffix).
    method : str
        How the node discretizes a continuous law: ``tustin`` or ``zoh``.
    prewarp_hz : float, optional
        Tustin's exact frequency, Hz (None: the plain bilinear map).
    allow_unstable : bool
        Accept the law even when its loop with the design model is unstable.
    meta : dict, optional
        Provenance written with the law.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    ControllerFileError
        A system that is not single-input single-output, of unspecified time base, or that a
        controller file cannot hold; one line.
    """
    import control

    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise ControllerFileError(f"{path}: the suffix must be one of {', '.join(SUFFIXES)}")
    try:
        sys = system if isinstance(system, control.StateSpace) else control.ss(system)
    except Exception as err:
        raise ControllerFileError(
            f"cannot make a state-space system of {type(system).__name__}: {err}"
        ) from err
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ControllerFileError(
            f"the law must have one input (tip displacement) and one output (voltage), "
            f"got {sys.ninputs} inputs and {sys.noutputs} outputs"
        )
    dt = sys.dt
    if dt is None or dt is True or isinstance(dt, bool):
        raise ControllerFileError(
            f"the system's time base is unspecified (dt = {dt!r}): give 0 (continuous) or the period in s"
        )
    controller = ControllerFile(
        law=path.stem if law is None else law,
        A=np.asarray(sys.A),
        B=np.asarray(sys.B),
        C=np.asarray(sys.C),
        D=np.asarray(sys.D),
        dt=float(dt),
        meta=dict(meta or {}),
        method=method,
        prewarp_hz=prewarp_hz,
        allow_unstable=allow_unstable,
    )
    return write_controller(path, controller)


def read_controller(path: str | Path) -> ControllerFile:
    """Read a controller file in the format of its suffix; raise ControllerFileError naming
    the file, the key and the problem.

    A YAML file is read through :mod:`acld_core.safe_files` (a regular file of at most
    :data:`MAX_CONTROLLER_FILE_BYTES`, plain YAML without aliases), and the matrices' shapes
    are checked against :data:`MAX_CONTROLLER_ORDER` on the nested lists, before any array
    is made or any eigenvalue computed. A ``.npz`` or ``.mat`` file is read whole within the
    same size limit, and its arrays' shapes are checked before they are unpacked.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".npz", ".mat"):
        return _read_arrays(path, suffix)
    document = read_format_document(
        path, "controller file", CONTROLLER_FORMAT, ControllerFileError, max_bytes=MAX_CONTROLLER_FILE_BYTES
    )
    where = f"controller file {path}"
    missing = [key for key in ("law", "dt", "A", "B", "C", "D") if key not in document]
    if missing:
        raise ControllerFileError(f"{where} lacks keys {missing}")
    # Size limits only, on the nested lists; ControllerFile checks the exact shapes.
    n = MAX_CONTROLLER_ORDER
    A, B, C, D = (
        expect_matrix(document[key], f"{where}: {key}", max_rows=n, max_cols=n, error=ControllerFileError)
        for key in "ABCD"
    )
    meta = document.get("meta")
    meta = {} if meta is None else dict(expect_mapping(meta, f"{where}: meta", error=ControllerFileError))
    try:
        return ControllerFile(
            law=document["law"],
            A=A,
            B=B,
            C=C,
            D=D,
            dt=document["dt"],
            meta=meta,
            method=document.get("method", "tustin"),
            prewarp_hz=document.get("prewarp_hz"),
            allow_unstable=document.get("allow_unstable", False),
        )
    except ControllerFileError as err:
        raise ControllerFileError(f"{where}: {err}") from err


def _read_arrays(path: Path, suffix: str) -> ControllerFile:
    """A ``.npz`` or ``.mat`` controller file (see the module docstring)."""
    where = f"controller file {path}"
    data = read_bytes(path, "controller file", max_bytes=MAX_CONTROLLER_FILE_BYTES, error=ControllerFileError)
    try:
        arrays = _load_npz(data, where) if suffix == ".npz" else _load_mat(data, where)
    except ControllerFileError:
        raise
    except Exception as err:  # a damaged archive: one line, whatever the library raised
        kind = "numpy .npz" if suffix == ".npz" else "MATLAB .mat"
        raise ControllerFileError(
            f"{where} is not a readable {kind} file: {type(err).__name__}: {' '.join(str(err).split())}"
        ) from err
    missing = [key for key in "ABCD" if key not in arrays]
    if "dt" not in arrays and "Ts" not in arrays:
        missing.append("dt (or Ts)")
    if missing:
        raise ControllerFileError(f"{where} lacks arrays {missing}")
    try:
        law = _text(arrays["law"], "law") if "law" in arrays else path.stem
        if "law" not in arrays and law_name_problem(law):
            raise ControllerFileError(
                f"the file has no law name and its file name {law!r} is none (a letter, then letters, "
                "digits, _ - or .): add a string variable law or rename the file"
            )
        meta = json.loads(_text(arrays["meta"], "meta")) if "meta" in arrays else {}
        if not isinstance(meta, dict):
            raise ControllerFileError("meta must be a JSON object")
        dt = _number(arrays["dt"] if "dt" in arrays else arrays["Ts"], "dt")
        if dt == -1:
            raise ControllerFileError(
                "dt = -1 (MATLAB's unspecified sample time): give the period in s, or 0 for a continuous law"
            )
        allow = _number(arrays["allow_unstable"], "allow_unstable") if "allow_unstable" in arrays else 0.0
        if allow not in (0.0, 1.0):
            raise ControllerFileError(f"allow_unstable must be 0 or 1, got {allow:g}")
        return ControllerFile(
            law=law,
            A=_matrix(arrays["A"]),
            B=_matrix(arrays["B"]),
            C=_matrix(arrays["C"]),
            D=_matrix(arrays["D"]),
            dt=dt,
            meta=meta,
            method=_text(arrays["method"], "method") if "method" in arrays else "tustin",
            prewarp_hz=_number(arrays["prewarp_hz"], "prewarp_hz") if "prewarp_hz" in arrays else None,
            allow_unstable=bool(allow),
        )
    except (ValueError, TypeError) as err:  # ControllerFileError and JSON's errors included
        raise ControllerFileError(f"{where}: {' '.join(str(err).split())}") from err


def _shape_problem(name: str, shape: tuple[int, ...]) -> str | None:
    """Why an array of ``shape`` cannot be a matrix or a scalar of a controller file, or None."""
    if len(shape) > 2:
        return f"{name} has {len(shape)} dimensions, shape {shape}"
    if any(size > MAX_CONTROLLER_ORDER for size in shape):
        return f"{name} has shape {shape}, more than the limit of {MAX_CONTROLLER_ORDER} per side"
    return None


def _load_npz(data: bytes, where: str) -> dict[str, np.ndarray]:
    """The arrays of an ``.npz`` archive, its unpacked size and shapes checked first."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        unpacked = sum(info.file_size for info in archive.infolist())
        if unpacked > MAX_UNPACKED_BYTES:
            raise ControllerFileError(
                f"{where} unpacks to {unpacked} bytes, more than the limit of {MAX_UNPACKED_BYTES}"
            )
    arrays: dict[str, np.ndarray] = {}
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        for name in archive.files:
            value = archive[name]
            problem = _shape_problem(name, value.shape)
            if problem:
                raise ControllerFileError(f"{where}: {problem}")
            arrays[name] = value
    return arrays


def _load_mat(data: bytes, where: str) -> dict[str, np.ndarray]:
    """The variables of a MATLAB 5 / 7 ``.mat`` file, their shapes checked before loading."""
    if data[:128].lstrip().startswith(b"MATLAB 7.3") or data[:8] == b"\x89HDF\r\n\x1a\n":
        raise ControllerFileError(f"{where} is a MATLAB 7.3 (HDF5) file: save it with -v7")
    try:
        listing = scipy.io.whosmat(io.BytesIO(data))
    except NotImplementedError as err:
        raise ControllerFileError(f"{where} is a MATLAB 7.3 (HDF5) file: save it with -v7") from err
    for name, shape, kind in listing:
        if kind not in MAT_CLASSES:
            # A struct, cell or sparse variable may unpack to far more than its shape says.
            raise ControllerFileError(
                f"{where}: {name} is a MATLAB {kind}; save full numeric matrices and strings"
            )
        problem = _shape_problem(name, tuple(shape))
        if problem:
            raise ControllerFileError(f"{where}: {problem}")
    loaded = scipy.io.loadmat(io.BytesIO(data), squeeze_me=False, mat_dtype=False)
    return {name: value for name, value in loaded.items() if not name.startswith("__")}


def _matrix(value: Any) -> np.ndarray:
    if not isinstance(value, np.ndarray):  # a MATLAB sparse matrix, as scipy.io reads one
        raise ControllerFileError(f"matrices must be full numeric arrays, got {type(value).__name__}")
    if value.dtype.kind not in "biuf":
        raise ControllerFileError(f"matrices must hold real numbers, got an array of {value.dtype}")
    return np.atleast_2d(np.asarray(value, dtype=float))


def _number(value: np.ndarray, name: str) -> float:
    if value.size != 1 or value.dtype.kind not in "biuf":
        raise ControllerFileError(
            f"{name} must be one real number, got an array of {value.dtype} shape {value.shape}"
        )
    return float(value.reshape(()))


def _text(value: np.ndarray, name: str) -> str:
    if value.dtype.kind != "U" or value.size != 1:
        raise ControllerFileError(
            f"{name} must be a string, got an array of {value.dtype} shape {value.shape}"
        )
    return str(value.reshape(()))
