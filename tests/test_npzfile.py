"""wbc.npzfile: atomic writes, the common header, every read failure a FileFormatError, typed entries."""

from __future__ import annotations

import os
import stat
import zipfile
import zlib

import numpy as np
import pytest

from wbc import npzfile
from wbc.errors import FileFormatError, InputError
from wbc.npzfile import Header, open_archive, read, write

HEADER = Header("test.format", 2, "thing")


def _entries():
    rng = np.random.default_rng(0)
    return {
        "x": rng.normal(size=(4, 3)),
        "specials": np.array([0.0, -0.0, 5e-324, np.nan, -np.inf, 1.7976931348623157e308]),
        "n": np.asarray(7),
        "flags": np.array([True, False]),
        "label": np.asarray("a label ∑"),
        "group/nested": np.arange(6, dtype=np.int32).reshape(2, 3),
        "file": np.asarray(1.5),  # names that np.savez would take as its own arguments
        "allow_pickle": np.asarray(2.5),
    }


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as z:
        entries = {k: z[k] for k in z.files}
    entries.update(changes)
    np.savez(path, **{k: v for k, v in entries.items() if v is not None})


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_is_exact_to_the_bit(tmp_path, compress):
    path = write(tmp_path / "a.npz", HEADER, _entries(), compress=compress)
    archive = read(path, "test.format", 2, "thing")
    assert archive.header == HEADER
    assert archive.names[:3] == ("format", "version", "kind")
    for name, value in _entries().items():
        got = archive.array(name)
        assert got.dtype == value.dtype and got.shape == value.shape and got.tobytes() == value.tobytes()
    with zipfile.ZipFile(path) as z:
        methods = {i.compress_type for i in z.infolist()}
    assert methods == {zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED}


def test_numpy_reads_what_it_writes_and_the_reverse(tmp_path):
    path = write(tmp_path / "a.npz", HEADER, _entries())
    with np.load(path, allow_pickle=False) as z:
        assert str(z["format"]) == "test.format" and int(z["version"]) == 2 and str(z["kind"]) == "thing"
    other = tmp_path / "b.npz"
    np.savez_compressed(other, **HEADER.entries(), x=np.arange(3.0))
    assert read(other, "test.format", 2, "thing").floats("x", (3,)).tolist() == [0.0, 1.0, 2.0]


def test_an_older_version_is_read_by_a_newer_reader(tmp_path):
    path = write(tmp_path / "a.npz", Header("test.format", 1, "thing"), {})
    assert read(path, "test.format", 3, "thing").header.version == 1


# ------------------------------------------------------------------ atomic writes
def _failing_after(monkeypatch, n_calls: int, target=np.lib.format, name="write_array"):
    real = getattr(target, name)
    calls = []

    def fail(*args, **kwargs):
        calls.append(1)
        if len(calls) == n_calls:
            raise OSError("disk full")
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, fail)
    return calls


@pytest.mark.parametrize("where", ["half-way through the members", "at the rename"])
def test_a_failed_write_leaves_the_previous_file_and_no_temporary_file(tmp_path, monkeypatch, where):
    path = write(tmp_path / "a.npz", HEADER, {"x": np.zeros(3)})
    before = path.read_bytes()
    if where == "at the rename":
        _failing_after(monkeypatch, 1, os, "replace")
    else:
        _failing_after(monkeypatch, 5)
    with pytest.raises(OSError, match="disk full"):
        write(path, HEADER, _entries())
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["a.npz"]


def test_a_failed_first_write_leaves_nothing(tmp_path, monkeypatch):
    _failing_after(monkeypatch, 2)
    with pytest.raises(OSError, match="disk full"):
        write(tmp_path / "a.npz", HEADER, _entries())
    assert os.listdir(tmp_path) == []


def test_the_data_is_fsynced_before_the_rename(tmp_path, monkeypatch):
    order = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(os, "fsync", lambda fd: (order.append("fsync"), real_fsync(fd))[1])
    monkeypatch.setattr(os, "replace", lambda a, b: (order.append("replace"), real_replace(a, b))[1])
    write(tmp_path / "a.npz", HEADER, {"x": np.zeros(3)})
    assert order[:2] == ["fsync", "replace"]


def test_a_new_file_follows_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        path = write(tmp_path / "a.npz", HEADER, {})
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o640


def test_what_cannot_be_stored_is_refused_before_anything_is_written(tmp_path):
    for entries, message in [({"x": np.array([{"a": 1}], dtype=object)}, "object array"),
                             ({"version": np.asarray(3)}, "reserved for the file header"),
                             ({"": np.zeros(1)}, "non-empty strings")]:
        with pytest.raises(InputError, match=message):
            write(tmp_path / "a.npz", HEADER, entries)
    with pytest.raises(InputError, match="needs a file name"):
        write(tmp_path / "..", HEADER, {})
    for bad in [("", 1, "k"), ("f", 0, "k"), ("f", 1.0, "k"), ("f", True, "k"), ("f", 1, "")]:
        with pytest.raises(InputError, match="file header"):
            Header(*bad)
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------- failing reads
def test_missing_file_directory_and_permission(tmp_path, monkeypatch):
    with pytest.raises(FileFormatError, match="nope.npz: no such file"):
        open_archive(tmp_path / "nope.npz")
    with pytest.raises(FileFormatError, match="is a directory"):
        open_archive(tmp_path)

    def denied(*args, **kwargs):  # root ignores file modes: ask the reader to face the error directly
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(npzfile, "open", denied, raising=False)
    with pytest.raises(FileFormatError, match="a.npz: permission denied"):
        open_archive(tmp_path / "a.npz")


def test_empty_truncated_and_foreign_files(tmp_path):
    path = write(tmp_path / "a.npz", HEADER, _entries())
    raw = path.read_bytes()
    for content in (b"", raw[: len(raw) // 2], raw[:-10], b"plain text, no zip"):
        path.write_bytes(content)
        with pytest.raises(FileFormatError, match="a.npz: is not an .npz archive"):
            open_archive(path)
    np.save(tmp_path / "single.npy", np.zeros(3))
    with pytest.raises(FileFormatError, match="single.npy: is not an .npz archive"):
        open_archive(tmp_path / "single.npy")


def _data_offset(raw: bytes, info: zipfile.ZipInfo) -> int:
    h = info.header_offset
    return h + 30 + int.from_bytes(raw[h + 26:h + 28], "little") + int.from_bytes(raw[h + 28:h + 30], "little")


def _corrupt(path, member, offset_in_data, value=None):
    raw = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        at = _data_offset(raw, z.getinfo(member)) + offset_in_data
    raw[at] = raw[at] ^ 0xFF if value is None else value
    path.write_bytes(bytes(raw))


def test_a_bad_zlib_stream_is_a_file_format_error(tmp_path):
    path = write(tmp_path / "z.npz", HEADER, _entries(), compress=True)
    _corrupt(path, "x.npy", 0, value=0x07)  # deflate block type 0b11 does not exist
    with zipfile.ZipFile(path) as z, pytest.raises(zlib.error):
        z.read("x.npy")  # the premise: zipfile lets zlib.error through
    with pytest.raises(FileFormatError, match="entry 'x' cannot be read.*error"):
        open_archive(path)


def test_a_flipped_byte_in_stored_data_fails_its_checksum(tmp_path):
    path = write(tmp_path / "c.npz", HEADER, _entries())
    _corrupt(path, "x.npy", 140)  # in the float data, after the .npy header
    with pytest.raises(FileFormatError, match="entry 'x' cannot be read.*CRC"):
        open_archive(path)


def test_members_that_are_not_plain_arrays(tmp_path):
    path = tmp_path / "m.npz"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("notes.txt", "hello")
    with pytest.raises(FileFormatError, match="member 'notes.txt' is not an .npy array"):
        open_archive(path)
    np.savez(path, **HEADER.entries(), obj=np.array([{"a": 1}], dtype=object))
    with pytest.raises(FileFormatError, match="entry 'obj' cannot be read.*pickle"):
        open_archive(path)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("bad.npy", b"\x93NUMPY\x01\x00\x10\x00{'descr': oops}   \n")
    with pytest.raises(FileFormatError, match="entry 'bad' cannot be read"):
        open_archive(path)


@pytest.mark.parametrize("change, message", [
    ({"format": None}, "not a 'test.format' file: it has no 'format' entry"),
    ({"format": np.asarray("other")}, "format is 'other', expected 'test.format'"),
    ({"format": np.asarray(3)}, "'format' must be text"),
    ({"version": None}, "has no 'version' entry"),
    ({"version": np.asarray(1.5)}, "'version' must be an integer"),
    ({"version": np.asarray(2.0)}, "'version' must be an integer"),
    ({"version": np.asarray(True)}, "'version' must be an integer"),
    ({"version": np.asarray([2])}, "'version' must be an integer"),
    ({"version": np.asarray("2")}, "'version' must be an integer"),
    ({"version": np.asarray(0)}, "'version' is 0; format versions start at 1"),
    ({"version": np.asarray(-1)}, "'version' is -1"),
    ({"version": np.asarray(3)}, "format version 3 is newer than this code reads \\(<= 2\\)"),
    ({"kind": None}, "missing entry 'kind'"),
    ({"kind": np.asarray("other")}, "holds a 'other', expected a 'thing'"),
])
def test_the_header_is_checked(tmp_path, change, message):
    path = write(tmp_path / "h.npz", HEADER, {})
    _rewrite(path, **change)
    with pytest.raises(FileFormatError, match="h.npz: .*" + message):
        read(path, "test.format", 2, "thing")


def test_a_kind_may_be_optional_for_layouts_older_than_the_header(tmp_path):
    path = write(tmp_path / "h.npz", HEADER, {})
    _rewrite(path, kind=None)
    assert read(path, "test.format", 2, "thing", kind_required=False).header.kind == "thing"
    _rewrite(path, kind=np.asarray("other"))
    with pytest.raises(FileFormatError, match="expected a 'thing'"):
        read(path, "test.format", 2, "thing", kind_required=False)


# ---------------------------------------------------------------- typed entries
def test_typed_entries(tmp_path):
    entries = {"i": np.asarray(3), "u": np.asarray(4, dtype=np.uint8), "f": np.asarray(2.5),
               "t": np.asarray("text"), "j": np.asarray('{"a": [1, 2]}'), "a": np.arange(6.0).reshape(2, 3),
               "ai": np.arange(3), "names": np.asarray(["x", "y"])}
    a = read(write(tmp_path / "t.npz", HEADER, entries), "test.format", 2, "thing")
    assert a.integer("i") == 3 and a.integer("u", minimum=4) == 4
    assert a.number("f", positive=True) == 2.5 and a.number("i") == 3.0
    assert a.text("t") == "text" and a.texts("names") == ["x", "y"]
    assert a.json("j", dict) == {"a": [1, 2]}
    assert a.floats("a", (2, 3)).dtype == np.float64 and a.floats("a", (None, 3)).shape == (2, 3)
    assert a.floats("ai", (None,)).dtype == np.float64


@pytest.mark.parametrize("call, message", [
    (lambda a: a.integer("f"), "'f' must be an integer, got a float64 array of shape \\(\\)"),
    (lambda a: a.integer("b"), "'b' must be an integer, got a bool"),
    (lambda a: a.integer("i", minimum=4), "'i' is 3, must be >= 4"),
    (lambda a: a.number("t"), "'t' must be a number"),
    (lambda a: a.number("nan"), "'nan' is nan, must be finite"),
    (lambda a: a.number("neg", positive=True), "'neg' is -1.0, must be > 0"),
    (lambda a: a.text("i"), "'i' must be text"),
    (lambda a: a.texts("t"), "'t' must be a 1-D array of text"),
    (lambda a: a.json("t"), "'t' is not valid JSON"),
    (lambda a: a.json("j", list), "'j' must hold a JSON list, got dict"),
    (lambda a: a.floats("a", (3, 2)), "'a' has shape \\(2, 3\\), expected \\(3, 2\\)"),
    (lambda a: a.floats("a", (None,)), "'a' has shape \\(2, 3\\), expected \\(any,\\)"),
    (lambda a: a.floats("t", ()), "'t' must be an array of real numbers"),
    (lambda a: a.floats("b", ()), "'b' must be an array of real numbers"),
    (lambda a: a.floats("bad", (3,)), "'bad' holds NaN or inf \\(first at index \\(1,\\)\\)"),
    (lambda a: a.floats("gone", (3,)), "missing entry 'gone'"),
])
def test_typed_entries_name_the_entry_and_the_problem(tmp_path, call, message):
    entries = {"i": np.asarray(3), "f": np.asarray(2.5), "b": np.asarray(True), "t": np.asarray("text"),
               "nan": np.asarray(np.nan), "neg": np.asarray(-1.0), "j": np.asarray("{}"),
               "a": np.arange(6.0).reshape(2, 3), "bad": np.array([0.0, np.inf, 1.0])}
    a = read(write(tmp_path / "t.npz", HEADER, entries), "test.format", 2, "thing")
    with pytest.raises(FileFormatError, match="t.npz: entry " + message if "missing" not in message
                       else "t.npz: " + message):
        call(a)


def test_a_path_must_be_a_path(tmp_path):
    with pytest.raises(InputError, match="str or os.PathLike"):
        open_archive(3)
    with pytest.raises(InputError, match="str or os.PathLike"):
        write(None, HEADER, {})
