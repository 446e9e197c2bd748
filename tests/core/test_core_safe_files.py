"""The one file loader: regular files only, bounded reads, plain YAML, paths kept inside.

Each hostile file of issue 16 is refused with one line naming the file and the cause, in
bounded time, and nothing is built from it.
"""

from __future__ import annotations

import os
import socket
import stat
import threading
from pathlib import Path

import pytest

from acld_core.errors import FormatError, PlantFileError
from acld_core.formats import MAX_PLANT_ORDER, read_manifest, read_plant
from acld_core.safe_files import (
    MAX_YAML_DEPTH,
    NEW_FILE_MODE,
    expect_mapping,
    expect_matrix,
    load_plain_yaml,
    path_inside,
    read_bytes,
    read_plain_yaml,
    read_text,
    replace_file,
)


class OwnError(ValueError):
    """Stands for a caller's own error type."""


def one_line(err: pytest.ExceptionInfo) -> str:
    message = str(err.value)
    assert "\n" not in message, message
    return message


def test_a_regular_file_is_read_whole_and_a_symlink_to_one_is_followed(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_bytes(b"x: 1\n")
    (tmp_path / "link.yaml").symlink_to(path)
    assert read_bytes(path, "test file") == b"x: 1\n"
    assert read_plain_yaml(tmp_path / "link.yaml", "test file") == {"x": 1}


def test_a_fifo_is_refused_at_once_without_a_writer(tmp_path):
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    (tmp_path / "link.yaml").symlink_to(fifo)
    for path in (fifo, tmp_path / "link.yaml"):
        # A blocking open would never return: run it aside and wait a bounded time for it.
        outcome: list[BaseException] = []

        def read(path: Path = path, outcome: list[BaseException] = outcome) -> None:
            try:
                read_text(path, "controller file", error=OwnError)
            except OwnError as err:
                outcome.append(err)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        reader.join(timeout=30.0)
        assert not reader.is_alive(), "the read blocked on the FIFO"
        assert len(outcome) == 1 and "is a FIFO, not a regular file" in str(outcome[0])
        assert "\n" not in str(outcome[0])


@pytest.mark.parametrize(
    ("make", "kind"),
    [
        pytest.param(lambda tmp: tmp, "a directory", id="directory"),
        pytest.param(lambda tmp: Path("/dev/zero"), "a character device", id="device"),
    ],
)
def test_directories_and_devices_are_refused(tmp_path, make, kind):
    path = make(tmp_path)
    with pytest.raises(FormatError) as err:
        read_bytes(path, "plant file")
    assert f"is {kind}, not a regular file" in one_line(err)


def test_a_socket_is_refused(tmp_path):
    path = tmp_path / "s"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        server.bind(str(path))
        with pytest.raises(FormatError, match="is a socket"):
            read_bytes(path, "plant file")
    finally:
        server.close()


def test_a_file_beyond_the_size_limit_is_refused_before_reading(tmp_path):
    path = tmp_path / "big.yaml"
    path.write_bytes(b"x" * 1025)
    with pytest.raises(FormatError) as err:
        read_bytes(path, "stack file", max_bytes=1024)
    assert "1025 bytes, more than the limit of 1024" in one_line(err)
    assert read_bytes(path, "stack file", max_bytes=1025) == b"x" * 1025
    with pytest.raises(ValueError, match="max_bytes"):
        read_bytes(path, "stack file", max_bytes=0)


def test_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(FormatError) as err:
        read_bytes(tmp_path / "none.yaml", "plant file")
    assert "cannot read plant file" in one_line(err) and "No such file" in str(err.value)


def test_binary_content_is_not_utf8_with_the_offset_of_the_first_bad_byte(tmp_path):
    path = tmp_path / "ls"
    path.write_bytes(b"\x7fELF\x02\x01\x01\x00" + bytes(range(256)))
    with pytest.raises(OwnError) as err:
        read_text(path, "controller file", error=OwnError)
    assert "is not UTF-8 text (byte 0x80 at offset 136)" in one_line(err)


def test_an_alias_bomb_is_refused_in_one_pass_over_its_text():
    lines = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 12)]
    bomb = "\n".join(lines) + "\n"
    assert len(bomb) < 2500  # 9**12 strings once expanded
    with pytest.raises(FormatError) as err:
        load_plain_yaml(bomb, "bag metadata")
    # Refused from the parser's events at the first anchor: nothing was built or expanded.
    assert "line 1: YAML anchors (&a0) are refused" in one_line(err)
    with pytest.raises(FormatError, match=r"aliases \(\*x\) are refused"):
        load_plain_yaml("a: *x\n", "bag metadata")


@pytest.mark.parametrize(
    "text",
    [
        "x: !!python/object/apply:os.system ['true']\n",
        "x: !!binary aGVsbG8=\n",
        "x: !!set {a: null}\n",
        "x: !!timestamp 2026-01-01\n",
        "x: !custom 1\n",
        "x: !!omap [a: 1]\n",
    ],
)
def test_non_plain_tags_are_refused(text):
    with pytest.raises(FormatError) as err:
        load_plain_yaml(text, "plant file p.yaml")
    assert "is not a plain type; refused" in one_line(err)


def test_plain_types_load_and_dates_and_merge_keys_stay_strings():
    document = load_plain_yaml("a: 1\nb: 2.5\nc: [x, null, true]\nd: 2026-01-01\n<<: {e: 1}\n", "t")
    assert document == {"a": 1, "b": 2.5, "c": ["x", None, True], "d": "2026-01-01", "<<": {"e": 1}}
    assert load_plain_yaml("x: !!str 1\ny: !!float 2\n", "t") == {"x": "1", "y": 2.0}


def test_deep_nesting_several_documents_and_huge_integers_are_one_line():
    with pytest.raises(FormatError, match=f"deeper than {MAX_YAML_DEPTH}"):
        load_plain_yaml("[" * 10_000 + "]" * 10_000, "t")
    with pytest.raises(FormatError, match="not valid YAML"):
        load_plain_yaml("a: 1\n---\nb: 2\n", "t")
    with pytest.raises(FormatError) as err:
        load_plain_yaml("x: " + "9" * 5000 + "\n", "t")
    assert "cannot be read as YAML" in one_line(err)


def test_schema_helpers_name_the_key():
    with pytest.raises(OwnError) as err:
        expect_mapping("x", "controller file c.yaml: meta", error=OwnError)
    assert one_line(err) == "controller file c.yaml: meta must be a mapping, got str"
    with pytest.raises(FormatError, match="has a key 1 of type int"):
        expect_mapping({1: 2}, "m")
    assert expect_matrix([[1, 2.5]], "A", max_rows=2, max_cols=2) == [[1.0, 2.5]]
    assert expect_matrix([1, 2], "C", max_rows=1, max_cols=2) == [[1.0, 2.0]]
    assert expect_matrix([], "A", max_rows=1, max_cols=1) == []
    for value, message in [
        ("x", "A must be a matrix"),
        ([[1], [1, 2]], "row 1 has 2 entries, row 0 has 1"),
        ([[True]], r"A\[0\]\[0\] must be a number, got bool"),
        ([["1"]], "must be a number, got str"),
        ([[float("nan")]], "NaN or infinite"),
        ([[0]] * 3, "3 rows, more than the limit of 2"),
        ([[0] * 3], "3 columns, more than the limit of 2"),
    ]:
        with pytest.raises(FormatError, match=message):
            expect_matrix(value, "A", max_rows=2, max_cols=2)


def test_a_huge_matrix_is_refused_by_its_row_count_before_its_entries_are_read():
    rows = [[0] * 2] * (MAX_PLANT_ORDER + 1)
    rows[-1] = ["not a number"]  # never looked at: the row count alone refuses the matrix
    with pytest.raises(FormatError, match=f"A has {MAX_PLANT_ORDER + 1} rows, more than the limit"):
        expect_matrix(rows, "A", max_rows=MAX_PLANT_ORDER, max_cols=MAX_PLANT_ORDER)


def test_paths_stay_inside_their_directory(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (tmp_path / "other").mkdir()
    assert path_inside("bag_0.mcap", bag, "bag file") == (bag / "bag_0.mcap").resolve()
    assert path_inside(bag / "sub" / "x.mcap", bag, "bag file") == (bag / "sub" / "x.mcap").resolve()
    (bag / "escape").symlink_to(tmp_path / "other")
    for hostile in ("../other/x.mcap", "/etc/passwd", "escape/x.mcap", "sub/../../x"):
        with pytest.raises(OwnError) as err:
            path_inside(hostile, bag, "bag file", error=OwnError)
        assert "leads outside" in one_line(err)
    with pytest.raises(FormatError, match="NUL"):
        path_inside("a\x00b", bag, "bag file")


def test_plant_file_keys_are_named_and_an_absurd_order_is_refused_before_numerics(tmp_path):
    path = tmp_path / "plant.yaml"
    base = (
        "format: acld-statespace/1\ndt: 0\ninputs: [speaker_force, control_voltage]\n"
        "outputs: [tip_displacement]\nA: [[-1]]\nB: [[1, 1]]\nC: [[1]]\nD: [[0, 0]]\n"
    )
    path.write_text(base + "meta: {}\n")
    assert read_plant(path).n_states == 1
    for tail, message in [
        ("meta: x\n", "plant file .*: meta must be a mapping, got str"),
        ("meta: {}\ninputs: 3\n", "inputs must be a list of strings, got int"),
        ("meta: {}\ndt: [1]\n", "dt must be a number"),
    ]:
        path.write_text(base + tail)
        with pytest.raises(PlantFileError, match=message):
            read_plant(path)
    order = MAX_PLANT_ORDER + 1
    path.write_text(base.replace("A: [[-1]]", "A: [" + ", ".join(["[0]"] * order) + "]"))
    with pytest.raises(PlantFileError, match=f"A has {order} rows, more than the limit"):
        read_plant(path)


def test_a_manifest_that_is_a_directory_is_one_line(tmp_path):
    (tmp_path / "manifest.yaml").mkdir()
    with pytest.raises(FormatError):
        read_manifest(tmp_path)


def test_replace_file_swaps_the_whole_file_and_a_failed_write_leaves_the_old_one(tmp_path):
    path = tmp_path / "plants" / "plant.yaml"
    assert replace_file(path, "old: 1\n") == path  # the missing directory is made
    assert stat.S_IMODE(path.stat().st_mode) == NEW_FILE_MODE
    path.chmod(0o640)
    with path.open("rb") as reader:  # a reader that opened the old file keeps reading it whole
        replace_file(path, b"new: 2\n")
        assert reader.read() == b"old: 1\n"
    assert path.read_bytes() == b"new: 2\n"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640  # the replaced file's permissions stay
    with pytest.raises(UnicodeEncodeError):
        replace_file(path, "broken: \udc80\n")  # fails after the temporary file was made
    assert path.read_bytes() == b"new: 2\n"
    assert sorted(p.name for p in path.parent.iterdir()) == ["plant.yaml"]  # no temporary left
