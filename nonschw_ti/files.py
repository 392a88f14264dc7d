"""Where a command may write its products: never onto one of its inputs, never over a file it did
not write (unless told to), and only into a folder that exists and can be written.

``check_output`` is called before anything is created, so a refused output leaves nothing behind.
"""
from __future__ import annotations

import contextlib
import os
import pathlib
import re
import stat
from typing import Callable, Iterable, Iterator

from .errors import NonschwError

#: The first bytes of an MCAP file (a journal is never replaced by a product).
MCAP_MAGIC = b"\x89MCAP0\r\n"
#: The first bytes of a rerun recording.
RRD_MAGIC = b"RRF2"
#: The application id our recordings carry (``products.recording.APP_ID``), near their start.
APP_ID = b"nonschw-ti"


class OutputError(NonschwError):
    """An output location that cannot or must not be written."""


def is_recording(path: pathlib.Path) -> bool:
    """True if ``path`` is a regular file (links followed) that starts like a rerun recording
    (.rrd); a FIFO or a device is not opened (it could block, or never end)."""
    if not _regular(path):
        return False
    try:
        with open(path, "rb") as fh:
            return fh.read(len(RRD_MAGIC)) == RRD_MAGIC
    except OSError:
        return False


#: Our application id as the store info of a recording encodes it: the ApplicationId message
#: (field 3, 12 bytes) holding exactly the string "nonschw-ti" (field 1, 10 bytes).
APP_ID_FIELD = b"\x1a\x0c\x0a\x0a" + APP_ID


def _first_message(path: pathlib.Path) -> bytes:
    """The first message of a rerun recording (its store info) as bytes, b"" if none reads."""
    if special_kind(path) is not None:
        return b""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return b""
    if not head.startswith(RRD_MAGIC) or len(head) < 28:
        return b""
    length = int.from_bytes(head[20:28], "little")  # (after the file header: the first message's length)
    return head[28:28 + min(length, 4096)]


def is_our_recording(path: pathlib.Path) -> bool:
    """True if ``path`` is a rerun recording written by nonschw-ti: its magic, then as its first
    message the store info whose application id is exactly ours (a mention of the name anywhere
    else, or an id that only starts with it, does not count)."""
    return APP_ID_FIELD in _first_message(path)


def stored_recording_id(path: pathlib.Path) -> str | None:
    """The recording id of one of our recordings (``products.recording.recording_id``: it names
    the data it shows), None for anything else. In the store info the id is the StoreId's
    field 2, between its kind (field 1, a recording: 1) and our application id (field 3)."""
    head = _first_message(path)
    for found in re.finditer(rb"\x08\x01\x12([\x01-\x7f])", head):
        start, length = found.end(), found.group(1)[0]
        if head[start + length:start + length + len(APP_ID_FIELD)] == APP_ID_FIELD:
            return head[start:start + length].decode("utf-8", "replace")
    return None


def png_text(data: bytes) -> dict:
    """The tEXt entries of a PNG ({keyword: text}), read chunk by chunk up to the image data."""
    out, pos = {}, 8
    while pos + 8 <= len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if kind in (b"IDAT", b"IEND") or len(body) < length:
            break
        if kind == b"tEXt" and b"\x00" in body:
            key, _, text = body.partition(b"\x00")
            out[key.decode("latin-1")] = text.decode("latin-1")
        pos += 12 + length
    return out


def is_our_figure(path: pathlib.Path) -> bool:
    """True if ``path`` is a PNG or PDF figure written by nonschw-ti: a PNG whose tEXt field
    Software is exactly ``nonschw-ti``, a PDF whose Info dictionary's Creator is exactly that
    (``products.plots`` writes both); a mention of the name anywhere else does not count."""
    if special_kind(path) is not None:
        return False
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 16)
            if head.startswith(b"%PDF"):
                fh.seek(max(0, os.fstat(fh.fileno()).st_size - (1 << 16)))
                tail = fh.read()  # (matplotlib writes the Info dictionary near the end)
                return b"/Creator (" + APP_ID + b")" in head + tail
    except OSError:
        return False
    return head.startswith(b"\x89PNG\r\n\x1a\n") and png_text(head).get("Software") == APP_ID.decode()


def _regular(path) -> bool:
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def _is_journal(path: pathlib.Path) -> bool:
    if not _regular(path):
        return False
    try:
        with open(path, "rb") as fh:
            return fh.read(len(MCAP_MAGIC)) == MCAP_MAGIC
    except OSError:
        return False


def special_kind(path) -> str | None:
    """What ``path`` is when it exists but is neither a regular file nor a folder, in words ("a
    symbolic link", "a FIFO", "a device", "a socket"); None otherwise (missing, file or folder).
    Links are not followed."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return None
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return None


def open_regular(path, flags: int, what: str) -> int:
    """A file descriptor of ``path`` opened with ``flags`` (O_CREAT may be among them), never
    through a symbolic link and never blocking on a FIFO: anything but a regular file there is an
    ``OutputError`` naming it as ``what`` (one line)."""
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK, 0o644)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be used as {what} ({exc.strerror}; a symbolic link or FIFO in "
                          f"its place?); remove it") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise OutputError(f"{path}: cannot be used as {what} (not a regular file); remove it")
    return fd


def _same_file(a: pathlib.Path, b: pathlib.Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except OSError:
        return False


def check_output(path, *, inputs: Iterable = (), overwrite: bool = False,
                 ours: Callable[[pathlib.Path], bool] = lambda p: False, what: str = "--out",
                 hint: str = "pass --overwrite to replace it") -> pathlib.Path:
    """``path`` if a product may be written there, else ``OutputError`` (one line).

    Refused: an input (the same file under any name), a folder, a path below a file, a missing or
    read-only folder, a journal (an MCAP file), and an existing file that ``ours`` does not
    recognise as one this package wrote, unless ``overwrite`` (``hint`` says what to do then)."""
    path = pathlib.Path(path)
    for source in inputs:
        if _same_file(path, pathlib.Path(source)):
            raise OutputError(f"{what} {path} is the input {source}; choose another file")
    kind = special_kind(path)
    if kind is not None:  # (refused before anything opens it: a FIFO would block, a link lead elsewhere)
        raise OutputError(f"{what} {path} is {kind}, not a regular file; refusing to write there")
    if path.is_dir():
        raise OutputError(f"{what} {path} is a folder; give a file name")
    parent = path.parent if str(path.parent) else pathlib.Path(".")
    for up in (parent, *parent.parents):
        if up.exists() and not up.is_dir():
            raise OutputError(f"{what} {path}: {up} is a file, not a folder")
        if up.exists():
            break
    if not parent.is_dir():
        raise OutputError(f"{what} {path}: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: the folder {parent} is not writable")
    if path.exists():
        if _is_journal(path):
            raise OutputError(f"{what} {path} is a scan journal (MCAP); a product never replaces one")
        if not overwrite and not ours(path):
            raise OutputError(f"{what} {path} exists and was not written by nonschw-ti; {hint}")
    return path


def check_folder(folder, *, what: str = "--out", create: bool = True) -> pathlib.Path:
    """``folder`` if outputs can be made in it (created if missing and ``create``), else
    ``OutputError``: a file in its place or above it, or a folder that cannot be written.
    Creates nothing when refused."""
    folder = pathlib.Path(folder)
    for up in (folder, *folder.parents):
        if up.exists() and not up.is_dir():
            raise OutputError(f"{what} {folder}: {up} is a file, not a folder")
        if up.exists():
            if not os.access(up, os.W_OK | os.X_OK):
                raise OutputError(f"{what} {folder}: {up} is not writable")
            break
    if create:
        folder.mkdir(parents=True, exist_ok=True)
    return folder


@contextlib.contextmanager
def naming_errors(path) -> Iterator[None]:
    """Within the block, an operating system's error that names no file (a write's: disk full, a
    file-size limit) is raised again naming ``path``, the product being written."""
    try:
        yield
    except OSError as exc:
        if exc.errno is None or exc.filename:
            raise
        raise OSError(exc.errno, exc.strerror, str(path)) from None


@contextlib.contextmanager
def replaced_atomically(path) -> Iterator[pathlib.Path]:
    """The one way a product file is written: the block writes the yielded temporary path (a new
    file, made here with O_EXCL and O_NOFOLLOW in ``path``'s own folder), which is then synced
    and moved over ``path`` in one rename. An old ``path`` stays as it was until the new file is
    complete; when the block fails (disk full, a file-size limit, ...) the temporary is removed."""
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.part-{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o644)
    os.close(fd)
    try:
        with naming_errors(path):
            yield tmp
        fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _sync_folder(path.parent)
    finally:
        if tmp.exists() or tmp.is_symlink():
            tmp.unlink()


def _sync_folder(folder: pathlib.Path) -> None:
    try:
        fd = os.open(folder if str(folder) else ".", os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
