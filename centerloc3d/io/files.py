"""File helpers shared by every writer and reader: atomic writes, safe paths, safe XML."""
from __future__ import annotations

import hashlib
import os
import re
import tempfile
from contextlib import contextmanager
from pathlib import Path, PurePosixPath, PureWindowsPath

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException


class DataFormatError(ValueError):
    """A data file is malformed: the message names the file and the field."""

    def __init__(self, path, field: str, message: str):
        self.path, self.field = str(path), field
        super().__init__(f"{path}: field '{field}': {message}")


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success it is renamed onto ``path``.

    A crash leaves ``path`` untouched (either absent or the old file): no
    partial file is ever visible under the final name.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_text_atomic(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def write_bytes_atomic(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())


def parse_xml(path):
    """Parse an untrusted XML file with defusedxml; errors name the file."""
    try:
        return SafeET.parse(str(path)).getroot()
    except DefusedXmlException as exc:
        raise DataFormatError(path, "xml", f"refused unsafe XML ({type(exc).__name__})") from None
    except SafeET.ParseError as exc:
        raise DataFormatError(path, "xml", f"malformed XML ({exc})") from None


_WINDOWS_ABS = re.compile(r"^[A-Za-z]:[\\/]")


def file_name_of(recorded: str) -> str:
    """The last component of a recorded path, Windows or POSIX separators."""
    name = PureWindowsPath(recorded).name if ("\\" in recorded or _WINDOWS_ABS.match(recorded)) else PurePosixPath(recorded).name
    return name


def resolve_in_root(recorded: str, root, subdir: str, *, source=None, field: str = "path", by_name: bool = False) -> Path:
    """Resolve a path recorded in a data file to a file inside ``root / subdir``.

    Official files record absolute paths of the annotator's machine (Windows
    paths too): those are resolved by file name inside ``root / subdir``.
    A relative path that climbs out of the root (``../..``) is refused, unless
    ``by_name`` (the official flat lists record paths relative to the official
    code's folder: only their file name is used). The result never lies
    outside ``root`` (symbolic links included).

    Raises:
        DataFormatError: naming ``source`` and ``field``.
    """
    root = Path(root).resolve()
    recorded = (recorded or "").strip()
    src = source or root
    if not recorded or "\x00" in recorded:
        raise DataFormatError(src, field, f"empty or invalid path {recorded!r}")
    is_abs = bool(_WINDOWS_ABS.match(recorded)) or recorded.startswith(("/", "\\"))
    if not is_abs and not by_name:
        parts = re.split(r"[\\/]+", recorded)
        depth = 0
        for part in parts:
            depth = depth - 1 if part == ".." else depth + (part not in ("", "."))
            if depth < 0:
                raise DataFormatError(src, field, f"path {recorded!r} points outside the dataset root {root}")
    name = file_name_of(recorded)
    if name in ("", ".", ".."):
        raise DataFormatError(src, field, f"path {recorded!r} names no file")
    candidate = (root / subdir / name).resolve()
    if root not in candidate.parents:
        raise DataFormatError(src, field, f"path {recorded!r} resolves outside the dataset root {root}")
    return candidate


def jpeg_complete(data: bytes) -> bool:
    """False for JPEG data cut short: no end-of-image marker after the start of its first scan (OpenCV decodes
    such a file without an error, the missing rows grey). True for complete JPEGs and for other formats.

    The marker segments before the first scan are walked by their lengths (an EXIF thumbnail's own
    end-of-image marker lies inside one); in the scan data a 0xFF byte is always followed by 0x00 or a
    restart marker, so 0xFF 0xD9 there can only be the end of the image. Bytes after it are allowed.
    """
    if data[:2] != b"\xff\xd8":
        return True
    pos, n = 2, len(data)
    while pos + 1 < n:
        if data[pos] != 0xFF:
            return True  # not a marker where one belongs: a broken file, left to the decoder to refuse
        marker = data[pos + 1]
        if marker == 0xFF:  # fill byte
            pos += 1
        elif marker == 0xDA:  # start of scan
            return data.find(b"\xff\xd9", pos + 2) >= 0
        elif marker == 0xD9:
            return True
        elif marker == 0x01 or 0xD0 <= marker <= 0xD7:  # markers without a length
            pos += 2
        else:
            if pos + 4 > n:
                return False
            pos += 2 + int.from_bytes(data[pos + 2:pos + 4], "big")
    return False


def require_complete_jpeg(path, data: bytes) -> bytes:
    """``data`` (the bytes of the image file ``path``) unless it is a JPEG cut short (:func:`jpeg_complete`):
    then :class:`DataFormatError` naming the file."""
    if not jpeg_complete(data):
        raise DataFormatError(path, "image", "JPEG cut short (no end-of-image marker after its image data)")
    return data


def file_digest(path) -> str:
    """SHA-256 of a file's bytes (hex), read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
