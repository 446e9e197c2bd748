"""The one loader of every file the testbed reads: regular files, bounded, plain YAML.

Every file a node or a command reads (plant, controller, stack, manifest, bag metadata) comes
through here, so a hostile or broken file gets one clear line instead of a crash or a hang:

* :func:`read_bytes` opens regular files only (a FIFO, a device, a directory, a socket, or a
  symbolic link to one of those is refused), never blocks (the file is opened with
  ``O_NONBLOCK`` and checked with ``fstat`` before the first byte is read) and reads at most
  ``max_bytes`` bytes;
* :func:`read_text` adds a strict UTF-8 decode whose error names the first bad byte;
* :func:`load_plain_yaml` parses YAML that holds only plain data (mappings, sequences,
  strings, integers, floats, booleans, null): anchors, aliases, explicit tags other than those
  of the plain types, merge keys and nesting deeper than :data:`MAX_YAML_DEPTH` are refused
  before anything is built, so an alias bomb costs one pass over its text. Dates stay strings.
* :func:`expect_mapping`, :func:`expect_matrix` validate a parsed document, naming the key;
  :func:`expect_matrix` checks the shape of a nested list against a size limit before any
  numerical array is made;
* :func:`path_inside` keeps a path inside the directory it belongs to;
* :func:`replace_file` is the one writer of those files: a reader in another process sees the
  old file or the new one, never a half-written one, and a failed write leaves the old intact.

Every function raises the exception class its caller passes as ``error`` (the caller's own
error type, such as a plant file error), with a message naming what was read, the path and
the cause, and chains the original exception.
"""

from __future__ import annotations

import math
import os
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import yaml

from acld_core.errors import FormatError

#: Default size limit of a file read through this module, bytes (32 MiB: a plant file of
#: order 1000 in full double precision is about 22 MB).
MAX_FILE_BYTES: Final = 32 * 1024 * 1024
#: Deepest nesting of sequences and mappings a YAML document may have.
MAX_YAML_DEPTH: Final = 64
#: Permissions of a file :func:`replace_file` creates (a temporary file is private, 0o600).
NEW_FILE_MODE: Final = 0o644
#: Tags of the plain types, the only explicit tags a document may carry.
PLAIN_TAGS: Final = frozenset(
    f"tag:yaml.org,2002:{name}" for name in ("str", "int", "float", "bool", "null", "seq", "map")
)

ErrorType = type[Exception]

_CHUNK_BYTES: Final = 1 << 20
_KINDS: Final = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def read_bytes(
    path: str | os.PathLike[str],
    what: str,
    *,
    max_bytes: int = MAX_FILE_BYTES,
    error: ErrorType = FormatError,
) -> bytes:
    """The content of the regular file ``path``, at most ``max_bytes`` bytes.

    Parameters
    ----------
    path : str or PathLike
        The file; a symbolic link is followed, and its target must be a regular file.
    what : str
        What the file is, for messages ("controller file").
    max_bytes : int
        Size limit, bytes (positive).
    error : type
        Exception class raised on every problem.

    Returns
    -------
    bytes
        The whole content, at most ``max_bytes`` bytes.

    Raises
    ------
    error
        Missing or unreadable file, not a regular file, or larger than ``max_bytes``.
    ValueError
        ``max_bytes`` is not a positive integer.
    """
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes <= 0:
        raise ValueError(f"max_bytes must be a positive number of bytes, got {max_bytes!r}")
    try:
        before = os.stat(path)
    except (OSError, ValueError) as err:
        raise error(f"cannot read {what} {path}: {_reason(err)}") from err
    if not stat.S_ISREG(before.st_mode):
        raise error(f"{what} {path} is {_kind(before.st_mode)}, not a regular file; refused")
    if before.st_size > max_bytes:
        raise error(f"{what} {path} has {before.st_size} bytes, more than the limit of {max_bytes}")
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise error(f"cannot read {what} {path}: {_reason(err)}") from err
    try:
        # The path may have been swapped for something else since the stat: judge what is open.
        opened = os.fstat(fd)
        if not stat.S_ISREG(opened.st_mode):
            raise error(f"{what} {path} is {_kind(opened.st_mode)}, not a regular file; refused")
        chunks: list[bytes] = []
        total = 0
        while total <= max_bytes:
            chunk = os.read(fd, min(_CHUNK_BYTES, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as err:
        raise error(f"cannot read {what} {path}: {_reason(err)}") from err
    finally:
        os.close(fd)
    if total > max_bytes:
        raise error(f"{what} {path} grew beyond the limit of {max_bytes} bytes while being read")
    return b"".join(chunks)


def read_text(
    path: str | os.PathLike[str],
    what: str,
    *,
    max_bytes: int = MAX_FILE_BYTES,
    error: ErrorType = FormatError,
) -> str:
    """The UTF-8 text of the regular file ``path`` (see :func:`read_bytes`).

    Parameters
    ----------
    path : str or PathLike
        The file; a symbolic link is followed, and its target must be a regular file.
    what : str
        What the file is, for messages ("controller file").
    max_bytes : int
        Size limit, bytes (positive).
    error : type
        Exception class raised on every problem.

    Returns
    -------
    str
        The decoded text.

    Raises
    ------
    error
        As :func:`read_bytes`, or the content is not UTF-8 (the message gives the offset and
        value of the first bad byte).
    """
    data = read_bytes(path, what, max_bytes=max_bytes, error=error)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(
            f"{what} {path} is not UTF-8 text (byte 0x{data[err.start]:02x} at offset {err.start})"
        ) from err


_LOADER_BASE: type = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_DROPPED_RESOLVERS: Final = frozenset(
    f"tag:yaml.org,2002:{name}" for name in ("timestamp", "merge", "value", "yaml")
)


class _PlainLoader(_LOADER_BASE):  # type: ignore[misc]
    """The safe loader without the implicit non-plain types (dates, merge keys, ``=``)."""


_PlainLoader.yaml_implicit_resolvers = {
    first: [(tag, regexp) for tag, regexp in resolvers if tag not in _DROPPED_RESOLVERS]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}


def _scan_events(text: str, where: str, error: ErrorType) -> None:
    """Refuse anchors, aliases, non-plain tags and deep nesting, from the parser's events."""
    depth = 0
    for event in yaml.parse(text, Loader=_LOADER_BASE):
        if isinstance(event, yaml.AliasEvent):
            line = event.start_mark.line + 1 if event.start_mark is not None else 0
            raise error(f"{where}: line {line}: YAML aliases (*{event.anchor}) are refused")
        if isinstance(event, yaml.NodeEvent):
            line = event.start_mark.line + 1 if event.start_mark is not None else 0
            if event.anchor is not None:
                raise error(f"{where}: line {line}: YAML anchors (&{event.anchor}) are refused")
            tag = getattr(event, "tag", None)
            if tag not in (None, "!") and tag not in PLAIN_TAGS:
                raise error(f"{where}: line {line}: YAML tag {tag!r} is not a plain type; refused")
            if isinstance(event, yaml.CollectionStartEvent):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise error(f"{where}: line {line}: nesting deeper than {MAX_YAML_DEPTH} levels")
        elif isinstance(event, yaml.CollectionEndEvent):
            depth -= 1


def load_plain_yaml(text: str, where: str, *, error: ErrorType = FormatError) -> Any:
    """The plain data of one YAML document ``text``; ``where`` names it in messages.

    Parameters
    ----------
    text : str
        The YAML text.
    where : str
        Names the document in messages (``"plant file p.yaml"``).
    error : type
        Exception class raised on every problem.

    Returns
    -------
    Any
        The document: dict, list, str, int, float, bool or None, nested (dates stay strings);
        None for an empty document.

    Raises
    ------
    error
        Not valid YAML, more than one document, or anything but plain data (see the module
        docstring).
    """
    try:
        _scan_events(text, where, error)
        return yaml.load(text, Loader=_PlainLoader)  # plain types only: see _scan_events
    except yaml.YAMLError as err:
        raise error(f"{where} is not valid YAML: {' '.join(str(err).split())}") from err
    except (ValueError, RecursionError, MemoryError) as err:
        if isinstance(err, error):
            raise
        raise error(f"{where} cannot be read as YAML: {type(err).__name__}: {err}") from err


def read_plain_yaml(
    path: str | os.PathLike[str],
    what: str,
    *,
    max_bytes: int = MAX_FILE_BYTES,
    error: ErrorType = FormatError,
) -> Any:
    """The plain YAML document in the regular file ``path`` (:func:`read_text`, then
    :func:`load_plain_yaml`).

    Parameters
    ----------
    path : str or PathLike
        The file; a symbolic link is followed, and its target must be a regular file.
    what : str
        What the file is, for messages ("controller file").
    max_bytes : int
        Size limit, bytes (positive).
    error : type
        Exception class raised on every problem.

    Returns
    -------
    Any
        The document's plain data (see :func:`load_plain_yaml`).

    Raises
    ------
    error
        As :func:`read_text` and :func:`load_plain_yaml`; the messages name ``what`` and
        ``path``.
    """
    text = read_text(path, what, max_bytes=max_bytes, error=error)
    return load_plain_yaml(text, f"{what} {path}", error=error)


def expect_mapping(value: Any, where: str, *, error: ErrorType = FormatError) -> dict[str, Any]:
    """``value`` if it is a mapping with string keys, else ``error`` naming ``where``.

    Parameters
    ----------
    value : Any
        The parsed YAML value.
    where : str
        Names the value in messages, for example ``"controller file c.yaml: meta"``.
    error : type
        Exception class raised when ``value`` is not such a mapping.

    Returns
    -------
    dict
        ``value`` itself.

    Raises
    ------
    error
        ``value`` is not a dict, or one of its keys is not a string.
    """
    if not isinstance(value, dict):
        raise error(f"{where} must be a mapping, got {_type_name(value)}")
    for key in value:
        if not isinstance(key, str):
            raise error(f"{where} has a key {key!r} of type {_type_name(key)}; keys must be strings")
    return value


def expect_matrix(
    value: Any,
    where: str,
    *,
    max_rows: int,
    max_cols: int,
    error: ErrorType = FormatError,
) -> list[list[float]]:
    """A matrix given as a nested list (rows of numbers), checked before any array is made.

    A plain list of numbers is one row; an empty list is a 0 x 0 matrix. Entries must be
    finite integers or floats (booleans are refused).

    Parameters
    ----------
    value : Any
        The parsed YAML value.
    where : str
        Names the value in messages (``"controller file c.yaml: A"``).
    max_rows, max_cols : int
        Size limits; a larger matrix is refused without reading its entries.
    error : type
        Exception class raised on every problem.

    Returns
    -------
    list of list of float
        The rows, shape (rows, columns) as nested lists.

    Raises
    ------
    error
        Not a list, more rows or columns than the limits, rows of unequal length, or an entry
        that is not a finite number.
    """
    if not isinstance(value, list):
        raise error(f"{where} must be a matrix (a list of rows), got {_type_name(value)}")
    rows = value if not value or isinstance(value[0], list) else [value]
    if len(rows) > max_rows:
        raise error(f"{where} has {len(rows)} rows, more than the limit of {max_rows}")
    width = len(rows[0]) if rows and isinstance(rows[0], list) else 0
    result: list[list[float]] = []
    for i, row in enumerate(rows):
        if not isinstance(row, list):
            raise error(f"{where}: row {i} must be a list of numbers, got {_type_name(row)}")
        if len(row) > max_cols:
            raise error(f"{where}: row {i} has {len(row)} columns, more than the limit of {max_cols}")
        if len(row) != width:
            raise error(f"{where}: row {i} has {len(row)} entries, row 0 has {width}")
        numbers: list[float] = []
        for j, entry in enumerate(row):
            if isinstance(entry, bool) or not isinstance(entry, (int, float)):
                raise error(f"{where}[{i}][{j}] must be a number, got {_type_name(entry)}")
            number = float(entry)
            if not math.isfinite(number):
                raise error(f"{where}[{i}][{j}] is NaN or infinite ({entry!r}); entries must be finite")
            numbers.append(number)
        result.append(numbers)
    return result


def expect_strings(value: Any, where: str, *, error: ErrorType = FormatError) -> list[str]:
    """``value`` if it is a list of strings, else ``error`` naming ``where``.

    Parameters
    ----------
    value : Any
        The parsed YAML value.
    where : str
        Names the value in messages (``"plant file p.yaml: inputs"``).
    error : type
        Exception class raised when ``value`` is not a list of strings.

    Returns
    -------
    list of str
        ``value`` itself.

    Raises
    ------
    error
        ``value`` is not a list, or one of its items is not a string.
    """
    if not isinstance(value, list):
        raise error(f"{where} must be a list of strings, got {_type_name(value)}")
    for i, item in enumerate(value):
        if not isinstance(item, str):
            raise error(f"{where}[{i}] must be a string, got {_type_name(item)}")
    return value


def path_inside(
    path: str | os.PathLike[str],
    directory: str | os.PathLike[str],
    what: str,
    *,
    error: ErrorType = FormatError,
) -> Path:
    """``path`` (relative to ``directory`` unless absolute), resolved, if it stays inside
    ``directory`` once symbolic links and ``..`` are resolved; else ``error``.

    Parameters
    ----------
    path : str or PathLike
        The path to check, absolute or relative to ``directory``.
    directory : str or PathLike
        The directory it must stay inside.
    what : str
        What the path is, for messages ("stack entry").
    error : type
        Exception class raised when the path leads outside.

    Returns
    -------
    Path
        The resolved path.

    Raises
    ------
    error
        ``path`` holds a NUL character, or leads outside ``directory``.
    """
    base = Path(directory).resolve()
    candidate = Path(path)
    if "\x00" in str(candidate):
        raise error(f"{what} {str(path)!r} holds a NUL character")
    if not candidate.is_absolute():
        candidate = base / candidate
    resolved = candidate.resolve()
    if resolved != base and base not in resolved.parents:
        raise error(f"{what} {str(path)!r} leads outside {directory}; refused")
    return resolved


def _type_name(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, Mapping):
        return "mapping"
    return type(value).__name__


def _reason(err: BaseException) -> str:
    if isinstance(err, OSError) and err.strerror:
        return err.strerror
    return str(err)


def replace_file(path: str | os.PathLike, content: str | bytes) -> Path:
    """Write ``content`` (text as UTF-8, or bytes) to ``path`` atomically; return the path.

    The content goes to a hidden temporary file beside ``path`` which then replaces it
    (``os.replace``): a node reading the file while a command rewrites it (a plant file the
    identifier refits, a controller file a design replaces) reads the old or the new document
    whole. Missing parent directories are made; on any failure the temporary file is removed and
    the old file is left as it was. The file keeps the permissions of the one it replaces
    (a new file is readable by all, ``0o644``, as a plain write would make it).

    Parameters
    ----------
    path : str or PathLike
        The file to write.
    content : str or bytes
        Its whole new content.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        try:
            mode = stat.S_IMODE(os.stat(path).st_mode)
        except FileNotFoundError:
            mode = NEW_FILE_MODE
        os.fchmod(fd, mode)
        with os.fdopen(fd, "wb") as stream:
            stream.write(content.encode("utf-8") if isinstance(content, str) else content)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return path
