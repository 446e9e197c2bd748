"""The controller file (format ``acld-controller/1``), written by ``design``, read by the node.

A controller file holds one discrete, single-input single-output voltage law::

    x[k+1] = A x[k] + B y[k]
    v[k]   = C x[k] + D y[k]

from the tip displacement y (m) to the control voltage v (V, positive feedback: the voltage
commanded is v itself), sampled at ``dt`` (s). Keys: ``format``, ``law`` (hinf or pd), ``dt``,
``A``, ``B``, ``C``, ``D`` (nested lists) and ``meta`` (free-form provenance: plant, weights,
gamma, gains, ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from acld_controller.errors import ControllerFileError
from acld_core.contract import CONTROLLER_FORMAT, LAWS
from acld_core.formats import plain_yaml_value, read_format_document
from acld_core.safe_files import expect_mapping, expect_matrix, replace_file

#: Largest controller order a controller file may hold (the built-in H-infinity designs have a
#: few states; a law of this order still runs well within one 5 ms sample period).
MAX_CONTROLLER_ORDER = 200
#: Size limit of a controller file, bytes (an order-200 law in full precision is about 1 MB).
MAX_CONTROLLER_FILE_BYTES = 2 * 1024 * 1024


@dataclass(frozen=True)
class ControllerFile:
    """A discrete voltage law as stored in a controller file.

    Attributes
    ----------
    law : str
        ``hinf`` or ``pd``.
    A, B, C, D : ndarray
        Shapes (n, n), (n, 1), (1, n), (1, 1); B in state per m, C and D in V.
    dt : float
        Sample period, s.
    meta : dict
        Provenance.
    """

    law: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ControllerFileError(f"law must be one of {list(LAWS)}, got {self.law!r}")
        if (
            isinstance(self.dt, bool)
            or not isinstance(self.dt, (int, float))
            or not (math.isfinite(self.dt) and self.dt > 0)
        ):
            raise ControllerFileError(f"dt must be a positive sample period in s, got {self.dt!r}")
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
        if A.shape != (n, n):
            raise ControllerFileError(f"A must be square, got shape {A.shape}")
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

    @property
    def order(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.A, self.B, self.C, self.D

    @property
    def spectral_radius(self) -> float:
        """Largest pole modulus (< 1: the law itself is stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.A)))) if self.order else 0.0


def write_controller(path: str | Path, controller: ControllerFile) -> Path:
    """Write ``controller`` to ``path`` atomically (a failed write leaves the old file intact)."""
    path = Path(path)
    document = {
        "format": CONTROLLER_FORMAT,
        "law": controller.law,
        "dt": controller.dt,
        "A": controller.A.tolist(),
        "B": controller.B.tolist(),
        "C": controller.C.tolist(),
        "D": controller.D.tolist(),
        "meta": plain_yaml_value(controller.meta),
    }
    return replace_file(path, yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120))


def read_controller(path: str | Path) -> ControllerFile:
    """Read a controller file; raise ControllerFileError naming the file, the key and the problem.

    The file is read through :mod:`acld_core.safe_files` (a regular file of at most
    :data:`MAX_CONTROLLER_FILE_BYTES`, plain YAML without aliases), and the matrices' shapes
    are checked against :data:`MAX_CONTROLLER_ORDER` on the nested lists, before any array
    is made or any eigenvalue computed.
    """
    path = Path(path)
    document = read_format_document(
        path, "controller file", CONTROLLER_FORMAT, ControllerFileError, max_bytes=MAX_CONTROLLER_FILE_BYTES
    )
    where = f"controller file {path}"
    missing = [key for key in ("law", "dt", "A", "B", "C", "D") if key not in document]
    if missing:
        raise ControllerFileError(f"{where} lacks keys {missing}")
    law = document["law"]
    if not isinstance(law, str):
        raise ControllerFileError(
            f"{where}: law must be a string, one of {list(LAWS)}, got {type(law).__name__}"
        )
    # Size limits only, on the nested lists; ControllerFile checks the exact shapes.
    n = MAX_CONTROLLER_ORDER
    A, B, C, D = (
        expect_matrix(document[key], f"{where}: {key}", max_rows=n, max_cols=n, error=ControllerFileError)
        for key in "ABCD"
    )
    meta = document.get("meta")
    meta = {} if meta is None else dict(expect_mapping(meta, f"{where}: meta", error=ControllerFileError))
    try:
        return ControllerFile(law=law, A=A, B=B, C=C, D=D, dt=document["dt"], meta=meta)
    except ControllerFileError as err:
        raise ControllerFileError(f"{where}: {err}") from err
