"""Writing files safely: every file the package writes goes through :func:`atomic_write`.

The data goes to a temporary file in the target's directory, which then replaces the
target in one ``os.replace``: a reader sees the old file or the new one, never a torn
one, and a failed write (full disk, an exception while drawing) leaves the old file
intact and no partial file behind. :func:`atomic_write_all` does the same for several
files that belong together (an ordered plan, its route, its picture): every file is
staged before any is replaced, so a failure leaves all of them as they were.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Sequence, Union

from ..errors import InvalidInputError

__all__ = ["atomic_write", "atomic_write_all", "check_output_path"]

#: What a file is written from: text (UTF-8), bytes, or a function writing the path it is given.
Data = Union[str, bytes, Callable[[Path], None]]


def _parent(p: Path) -> Path:
    return p.parent if str(p.parent) else Path(".")


def _temp_in(p: Path) -> tuple[int, Path]:
    """A new temporary file beside ``p`` (same suffix, so suffix-driven writers pick the format)."""
    fd, name = tempfile.mkstemp(dir=_parent(p), prefix=f".{p.name}.", suffix=f".tmp{p.suffix}")
    return fd, Path(name)


def _cannot(path: str | Path, e: OSError) -> InvalidInputError:
    return InvalidInputError(f"cannot write {path}: {e.strerror or e}.")


def check_output_path(path: str | Path) -> Path:
    """Check, before any long computation, that ``path`` can be written.

    The check creates (and removes) an empty temporary file in the target's directory, the
    way :func:`atomic_write` will: permission bits do not tell (root passes them, and still
    cannot create files under ``/proc`` or ``/sys`` or on a read-only file system).

    Raises
    ------
    InvalidInputError
        The parent directory does not exist, ``path`` is a directory, or no file can be
        created beside it.
    """
    p = Path(path)
    if p.is_dir():
        raise InvalidInputError(f"cannot write {path}: it is a directory.")
    parent = _parent(p)
    if not parent.is_dir():
        raise InvalidInputError(f"cannot write {path}: directory {parent} does not exist.")
    try:
        fd, tmp = _temp_in(p)
    except OSError as e:
        raise _cannot(path, e) from None
    os.close(fd)
    tmp.unlink(missing_ok=True)
    return p


def _new_file_mode(target: Path) -> int:
    # mkstemp creates 0600; the file should get the mode a plain open() would give it.
    try:
        return os.stat(target).st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def _stage(p: Path, data: Data) -> Path:
    """Write ``data`` to a new temporary file beside ``p``; return it (removed on any failure)."""
    fd, tmp = _temp_in(p)
    try:
        with os.fdopen(fd, "wb") as f:
            if isinstance(data, str):
                f.write(data.encode("utf-8"))
            elif isinstance(data, (bytes, bytearray)):
                f.write(data)
        if callable(data):
            data(tmp)
        os.chmod(tmp, _new_file_mode(p))
    except BaseException:
        tmp.unlink(missing_ok=True)  # Ctrl-C or a failing callback: no partial file left
        raise
    return tmp


def atomic_write(path: str | Path, data: Data) -> Path:
    """Write ``data`` to ``path`` atomically; return the path.

    Parameters
    ----------
    path : str or Path
        The target; its directory must exist.
    data : str, bytes or callable
        Text (UTF-8), bytes, or a function that writes the file at the temporary path it is
        given (e.g. ``lambda tmp: fig.savefig(tmp)``; the temporary name keeps the suffix of
        ``path``, so tools that pick the format by suffix pick the right one).

    Raises
    ------
    InvalidInputError
        The file cannot be written (one line, naming it); the target is left as it was.
    """
    return atomic_write_all([(path, data)])[0]


def atomic_write_all(items: Sequence[tuple[str | Path, Data]]) -> list[Path]:
    """Write several files, all or none; return their paths.

    Every file is first staged in a temporary file beside its target; only when all are
    staged are the targets replaced. Should a replacement fail, the targets already replaced
    get their old content back (a target that did not exist is removed again).

    Parameters
    ----------
    items : sequence of (path, data)
        Each target and its data, as for :func:`atomic_write`.

    Raises
    ------
    InvalidInputError
        A file cannot be written (one line, naming it); every target is left as it was.
    """
    paths = [check_output_path(path) for path, _ in items]
    staged: list[Path] = []
    try:
        for p, (path, data) in zip(paths, items):
            try:
                staged.append(_stage(p, data))
            except OSError as e:
                raise _cannot(path, e) from None
        _replace_all(paths, staged, [path for path, _ in items])
    finally:
        for tmp in staged:
            tmp.unlink(missing_ok=True)
    return paths


def _replace_all(paths: list[Path], staged: list[Path], names: list[str | Path]) -> None:
    """Move every staged file onto its target; on a failure put the replaced ones back."""
    import shutil

    done: list[tuple[Path, Path | None]] = []  # replaced targets and their old content (None: new)
    try:
        for p, tmp, name in zip(paths, staged, names):
            backup = None
            try:
                if len(paths) > 1 and p.exists():  # a lone file needs no backup: replace is atomic
                    fd, backup = _temp_in(p)
                    os.close(fd)
                    shutil.copy2(p, backup)
                os.replace(tmp, p)
            except OSError as e:
                if backup is not None:
                    backup.unlink(missing_ok=True)
                raise _cannot(name, e) from None
            done.append((p, backup))
    except BaseException:
        for p, backup in reversed(done):
            if backup is None:
                p.unlink(missing_ok=True)
            else:
                os.replace(backup, p)
        raise
    finally:
        for _, backup in done:
            if backup is not None:
                backup.unlink(missing_ok=True)
