"""The testbed's YAML file formats: the shared reader and the plant file.

Every testbed file is one YAML mapping with a ``format`` key (see :mod:`acld_core.contract`):
the plant model ``acld-statespace/1`` (written by ``model`` and ``era``, read by ``design``),
the controller ``acld-controller/1`` (its reader and writer live with the controller) and the
experiment manifest ``acld-experiment/1``. The plant file holds ``format``, ``dt`` (0 for
continuous time, else s), ``inputs`` (``[speaker_force, control_voltage]``), ``outputs``
(``[tip_displacement]``), the matrices ``A``, ``B``, ``C``, ``D`` as nested lists and ``meta``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from acld_core.contract import MANIFEST, MANIFEST_FORMAT, PLANT_FORMAT
from acld_core.errors import FormatError, PlantFileError
from acld_core.linsys import PlantModel
from acld_core.safe_files import (
    MAX_FILE_BYTES,
    expect_mapping,
    expect_matrix,
    expect_strings,
    read_plain_yaml,
    replace_file,
)

#: Largest state dimension of a plant file (the 20-element beam model has 800 states).
MAX_PLANT_ORDER = 1000
#: Largest number of inputs or outputs of a plant file.
MAX_PLANT_CHANNELS = 16


def write_plant(path: str | Path, model: PlantModel) -> Path:
    """Write ``model`` as a plant file (format acld-statespace/1) and return its path.

    Parameters
    ----------
    path : str or Path
        The file to write, replaced atomically if it exists (:func:`safe_files.replace_file`:
        a reader sees the old or the new file whole); missing parent directories are made.
    model : PlantModel
        The plant: ``A``, ``B``, ``C``, ``D`` of shapes (n, n), (n, m), (p, n), (p, m),
        ``dt`` in s (0 for continuous time), the input and output names and ``meta`` (numpy
        values in it are written as plain numbers and lists).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    document = {
        "format": PLANT_FORMAT,
        "dt": float(model.dt),
        "inputs": list(model.inputs),
        "outputs": list(model.outputs),
        "A": model.A.tolist(),
        "B": model.B.tolist(),
        "C": model.C.tolist(),
        "D": model.D.tolist(),
        "meta": plain_yaml_value(model.meta),
    }
    return replace_file(path, yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=120))


def read_format_document(
    path: Path,
    what: str,
    expected_format: str,
    error: type[Exception],
    max_bytes: int = MAX_FILE_BYTES,
) -> dict:
    """The YAML mapping in ``path`` whose ``format`` key is ``expected_format``.

    Shared by the testbed's file formats and read through :mod:`acld_core.safe_files`
    (regular files only, at most ``max_bytes`` bytes, plain YAML without aliases); every
    problem raises ``error`` naming ``what`` (for example "plant file"), the path and the cause.

    Parameters
    ----------
    path : Path
        The file to read.
    what : str
        What the file is, for messages ("plant file").
    expected_format : str
        The value its ``format`` key must have (e.g. ``"acld-statespace/1"``).
    error : type
        Exception class raised on every problem.
    max_bytes : int
        Size limit of the file, bytes.

    Returns
    -------
    dict
        The document, with its ``format`` key.

    Raises
    ------
    error
        The file cannot be read as plain YAML (see :func:`acld_core.safe_files.read_plain_yaml`),
        is not a mapping, or has another format.
    """
    document = read_plain_yaml(path, what, max_bytes=max_bytes, error=error)
    if not isinstance(document, dict):
        raise error(f"{what} {path} must hold a mapping, got {type(document).__name__}")
    if document.get("format") != expected_format:
        raise error(f"{what} {path} has format {document.get('format')!r}, expected {expected_format!r}")
    return document


def read_plant(path: str | Path) -> PlantModel:
    """Read a plant file (format acld-statespace/1); raise PlantFileError naming the problem.

    Parameters
    ----------
    path : str or Path
        The plant file.

    Returns
    -------
    PlantModel
        The plant: ``A``, ``B``, ``C``, ``D`` of shapes (n, n), (n, m), (p, n), (p, m) with
        n <= :data:`MAX_PLANT_ORDER` and m, p <= :data:`MAX_PLANT_CHANNELS`, ``dt`` in s (0 for
        continuous time), the input and output names and ``meta`` (empty when absent).

    Raises
    ------
    PlantFileError
        The file cannot be read, has another format, lacks a key, has a matrix that is not a
        finite numeric nested list within the size limits, a ``dt`` that is not a number,
        names that are not strings, or matrices whose shapes do not fit together.
    """
    path = Path(path)
    document = read_format_document(path, "plant file", PLANT_FORMAT, PlantFileError)
    missing = [key for key in ("dt", "inputs", "outputs", "A", "B", "C", "D") if key not in document]
    if missing:
        raise PlantFileError(f"plant file {path} lacks keys {missing}")
    where = f"plant file {path}"
    # Shapes and sizes are checked on the nested lists, before any array is made.
    n, io = MAX_PLANT_ORDER, MAX_PLANT_CHANNELS
    A, B, C, D = (
        np.asarray(
            expect_matrix(
                document[key], f"{where}: {key}", max_rows=rows, max_cols=cols, error=PlantFileError
            )
        )
        for key, rows, cols in (("A", n, n), ("B", n, io), ("C", io, n), ("D", io, io))
    )
    dt = document["dt"]
    if isinstance(dt, bool) or not isinstance(dt, (int, float)):
        raise PlantFileError(f"{where}: dt must be a number (s), got {type(dt).__name__}")
    inputs = tuple(expect_strings(document["inputs"], f"{where}: inputs", error=PlantFileError))
    outputs = tuple(expect_strings(document["outputs"], f"{where}: outputs", error=PlantFileError))
    meta = document.get("meta")
    meta = {} if meta is None else dict(expect_mapping(meta, f"{where}: meta", error=PlantFileError))
    try:
        return PlantModel(A=A, B=B, C=C, D=D, dt=float(dt), inputs=inputs, outputs=outputs, meta=meta)
    except (TypeError, ValueError) as err:
        raise PlantFileError(f"plant file {path}: {err}") from err


def plain_yaml_value(value: Any) -> Any:
    """Convert numpy scalars and arrays inside ``value`` to plain Python for YAML.

    Parameters
    ----------
    value : Any
        A value, possibly nested in dicts, lists and tuples.

    Returns
    -------
    Any
        The same structure with dict keys made strings, tuples made lists, arrays made nested
        lists and numpy scalars made Python numbers; other values unchanged.
    """
    if isinstance(value, dict):
        return {str(key): plain_yaml_value(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_yaml_value(item) for item in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_manifest(results: str | os.PathLike, manifest: dict[str, Any]) -> Path:
    """Write an experiment's manifest (``manifest.yaml``, format acld-experiment/1) into the
    results directory ``results``; return its path.

    Parameters
    ----------
    results : str or PathLike
        The experiment's results directory (it must exist).
    manifest : dict
        The manifest; its ``format`` key must be ``acld-experiment/1``. Numpy values are
        written as plain numbers and lists.

    Returns
    -------
    Path
        The manifest file written.

    Raises
    ------
    FormatError
        ``manifest`` has another format.
    """
    if manifest.get("format") != MANIFEST_FORMAT:
        raise FormatError(f"a manifest must have format {MANIFEST_FORMAT!r}, got {manifest.get('format')!r}")
    path = Path(results) / MANIFEST
    return replace_file(path, yaml.safe_dump(plain_yaml_value(manifest), sort_keys=False))


def read_manifest(results: str | os.PathLike) -> dict[str, Any]:
    """The manifest of the experiment whose results directory is ``results``.

    Parameters
    ----------
    results : str or PathLike
        The experiment's results directory.

    Returns
    -------
    dict
        The manifest document, with its ``format`` key.

    Raises
    ------
    FormatError
        No manifest there (the experiment has not run), or a file of another format.
    """
    path = Path(results) / MANIFEST
    if not path.is_file():
        raise FormatError(f"no experiment manifest at {path}; run the experiment first")
    return read_format_document(path, "experiment manifest", MANIFEST_FORMAT, FormatError)
