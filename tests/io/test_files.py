"""File helpers: atomic writes, paths confined to the dataset root, safe XML."""
from __future__ import annotations

import os
from pathlib import Path

import pytest

from centerloc3d.io import DataFormatError, atomic_path, resolve_in_root, write_bytes_atomic, write_text_atomic
from centerloc3d.io.files import file_name_of, parse_xml

BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<annotation><filename>&lol4;</filename></annotation>
"""


# --------------------------------------------------------------------------- atomic writes
def test_write_text_atomic_leaves_no_temp_file(tmp_path):
    target = tmp_path / "out" / "a.xml"
    write_text_atomic(target, "hello\n")
    assert target.read_text(encoding="utf-8") == "hello\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.xml"]


def test_write_text_atomic_replaces_old_content(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    write_text_atomic(target, "new")
    assert target.read_text() == "new"
    assert os.listdir(tmp_path) == ["a.txt"]


def test_write_bytes_atomic(tmp_path):
    target = tmp_path / "b.bin"
    write_bytes_atomic(target, b"\x00\x01\xff")
    assert target.read_bytes() == b"\x00\x01\xff"
    assert os.listdir(tmp_path) == ["b.bin"]


def test_atomic_path_exception_keeps_old_content(tmp_path):
    target = tmp_path / "c.txt"
    target.write_text("old content")
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_path(target) as tmp:
            assert tmp != target and tmp.parent == target.parent
            tmp.write_text("half-written new content")
            raise RuntimeError("boom")
    assert target.read_text() == "old content"
    assert os.listdir(tmp_path) == ["c.txt"]


def test_atomic_path_exception_creates_nothing(tmp_path):
    target = tmp_path / "d.txt"
    with pytest.raises(KeyError):
        with atomic_path(target) as tmp:
            tmp.write_text("x")
            raise KeyError("k")
    assert os.listdir(tmp_path) == []


# --------------------------------------------------------------------------- paths inside the root
@pytest.fixture
def root(tmp_path):
    r = tmp_path / "root"
    (r / "JPEGImages").mkdir(parents=True)
    (r / "Calib").mkdir()
    (r / "JPEGImages" / "session0_center_000000.jpg").write_bytes(b"jpg")
    return r


@pytest.mark.parametrize("recorded", [
    "E:/PythonCodes/labelimg3d_v3/Labelimg3D/dataset_demo/session0_center_000000.jpg",
    r"E:\PythonCodes\labelimg3d_v3\dataset_demo\session0_center_000000.jpg",
    "/home/annotator/data/session0_center_000000.jpg",
    "JPEGImages/session0_center_000000.jpg",
    "session0_center_000000.jpg",
])
def test_resolve_in_root_by_file_name(recorded, root):
    got = resolve_in_root(recorded, root, "JPEGImages")
    assert got == (root / "JPEGImages" / "session0_center_000000.jpg").resolve()
    assert got.exists()


def test_file_name_of_windows_and_posix():
    assert file_name_of(r"../DATAdevkit/DATA2021/Calib\session0_centre_calibParams.xml") == "session0_centre_calibParams.xml"
    assert file_name_of("E:/a/b/c.xml") == "c.xml"
    assert file_name_of("/a/b/c.xml") == "c.xml"


@pytest.mark.parametrize("recorded", ["../../etc/passwd", r"..\..\etc\passwd", "JPEGImages/../../../etc/passwd"])
def test_resolve_in_root_refuses_climbing_relative_path(recorded, root):
    with pytest.raises(DataFormatError, match="outside") as info:
        resolve_in_root(recorded, root, "JPEGImages", source="ann.xml", field="filename")
    assert info.value.field == "filename" and info.value.path == "ann.xml"


@pytest.mark.parametrize("recorded", ["", "   ", "a\x00b.jpg", "E:/data/.."])
def test_resolve_in_root_refuses_empty_or_invalid(recorded, root):
    with pytest.raises(DataFormatError):
        resolve_in_root(recorded, root, "JPEGImages")


def test_resolve_in_root_refuses_symlink_escaping_root(root, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.jpg").write_bytes(b"secret")
    (root / "JPEGImages" / "evil.jpg").symlink_to(outside / "secret.jpg")
    with pytest.raises(DataFormatError, match="outside"):
        resolve_in_root("E:/x/evil.jpg", root, "JPEGImages")


def test_resolve_in_root_refuses_symlinked_subdir_escaping_root(root, tmp_path):
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    (root / "Calib").rmdir()
    (root / "Calib").symlink_to(outside, target_is_directory=True)
    with pytest.raises(DataFormatError, match="outside"):
        resolve_in_root("calib.xml", root, "Calib")


def test_resolve_in_root_allows_symlink_inside_root(root):
    (root / "JPEGImages" / "alias.jpg").symlink_to(root / "JPEGImages" / "session0_center_000000.jpg")
    got = resolve_in_root("alias.jpg", root, "JPEGImages")
    assert got == (root / "JPEGImages" / "session0_center_000000.jpg").resolve()


# --------------------------------------------------------------------------- safe XML
def test_parse_xml_refuses_entity_expansion(tmp_path):
    path = tmp_path / "bomb.xml"
    path.write_text(BILLION_LAUGHS)
    with pytest.raises(DataFormatError, match="unsafe") as info:
        parse_xml(path)
    assert info.value.path == str(path) and info.value.field == "xml"


def test_parse_xml_refuses_external_entity(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("top secret")
    path = tmp_path / "xxe.xml"
    path.write_text(f'<?xml version="1.0"?>\n<!DOCTYPE a [<!ENTITY x SYSTEM "file://{secret}">]>\n<a>&x;</a>\n')
    with pytest.raises(DataFormatError):
        parse_xml(path)


def test_parse_xml_malformed_names_the_file(tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text("<annotation><filename>x</filename>")
    with pytest.raises(DataFormatError, match="bad.xml") as info:
        parse_xml(path)
    assert info.value.field == "xml"


def test_data_format_error_message():
    err = DataFormatError(Path("/d/a.xml"), "object[0]/bbox2d", "expected 4 numbers")
    assert str(err) == "/d/a.xml: field 'object[0]/bbox2d': expected 4 numbers"
    assert isinstance(err, ValueError)
