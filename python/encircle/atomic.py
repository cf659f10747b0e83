"""Writing outputs atomically, never through a symlink, into folders that are complete or absent.

Every file encircle writes (the CLI's metrics, figures, animations and reports, saved policies)
goes through :func:`replacing`: the content is written to a temporary file in the destination's
folder and moved over the destination with :func:`os.replace`, so a reader sees the old file or
the new one, never a truncated one. A destination that is a symlink is refused rather than
followed.

A run that writes several files writes them into :func:`output_folder`: a hidden staging folder
``.NAME.partial-XXXXXXXX`` beside the destination, renamed to the destination only once everything
is written. An interrupted or failed run leaves the previous folder untouched (and at most a
``.partial`` folder, removed on any Python-level failure). An existing destination is refused
unless ``overwrite=True``.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Iterator
from pathlib import Path

from encircle.exceptions import OutputError

__all__ = [
    "check_output_folder",
    "output_folder",
    "refuse_symlink",
    "replacing",
    "write_bytes",
    "write_text",
]


def _fresh(path: Path, tag: str, *, folder: bool) -> Path:
    """Creates and returns a new hidden file or folder ``.NAME.TAG-XXXXXXXX[SUFFIX]`` beside
    `path`. Created exclusively (never an existing path, never through a symlink) with the
    usual permissions (0o666 or 0o777 less the umask), as a plain ``open`` would."""
    while True:
        suffix = "" if folder else path.suffix
        candidate = path.parent / f".{path.name}.{tag}-{secrets.token_hex(4)}{suffix}"
        try:
            if folder:
                candidate.mkdir(mode=0o777)
            else:
                os.close(os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
        except FileExistsError:
            continue
        return candidate


def refuse_symlink(path: Path) -> None:
    """Raises :class:`OutputError` if `path` is a symlink (dangling or not)."""
    if path.is_symlink():
        raise OutputError(f"refusing to write through the symlink `{path}`")


@contextlib.contextmanager
def replacing(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary path beside `path` with the same suffix (writers that pick the format
    from it keep working); when the block ends normally the temporary file replaces `path`,
    otherwise it is removed. The folder of `path` must exist."""
    path = Path(path)
    refuse_symlink(path)
    temp = _fresh(path, "tmp", folder=False)
    try:
        yield temp
        refuse_symlink(path)
        os.replace(temp, path)
    finally:
        temp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Writes `data` to `path` atomically (see :func:`replacing`); returns the path."""
    with replacing(path) as temp:
        temp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Writes `text` (UTF-8) to `path` atomically (see :func:`replacing`); returns the path."""
    return write_bytes(path, text.encode())


@contextlib.contextmanager
def output_folder(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yields a fresh staging folder to write a run's files into; when the block ends normally
    it becomes `path` (replacing an existing folder only with `overwrite`), otherwise it is
    removed and `path` is left as it was. Call :func:`check_output_folder` first to fail
    before the work rather than after it."""
    path = Path(path)
    check_output_folder(path, overwrite=overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    staging = _fresh(path, "partial", folder=True)
    try:
        yield staging
        check_output_folder(path, overwrite=overwrite)
        if path.exists():
            _swap(staging, path)
        else:
            os.replace(staging, path)
    finally:
        if staging.exists():
            shutil.rmtree(staging)


def _swap(staging: Path, path: Path) -> None:
    """Replaces the folder `path` by `staging`, moving the old folder aside first so that
    `path` is at every moment the old complete folder or the new one; a failed move puts the
    old folder back and leaves no ``.old`` folder behind."""
    old = _fresh(path, "old", folder=True)
    aside = old / path.name
    try:
        os.replace(path, aside)
    except BaseException:
        old.rmdir()
        raise
    try:
        os.replace(staging, path)
    except BaseException:
        os.replace(aside, path)
        old.rmdir()
        raise
    shutil.rmtree(old)


def check_output_folder(path: str | os.PathLike[str], *, overwrite: bool = False) -> None:
    """Raises :class:`OutputError` if `path` is a symlink, exists as something other than a
    folder, lies under a file, is or holds the working directory (which cannot be moved aside),
    or exists at all without `overwrite`."""
    path = Path(path)
    refuse_symlink(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"output folder `{path}` exists and is not a folder")
    for parent in path.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputError(
                f"output folder `{path}` cannot be made: `{parent}` exists and is not a folder"
            )
    resolved = path.resolve()
    if Path.cwd().is_relative_to(resolved):
        raise OutputError(
            f"output folder `{path}` is or holds the working directory, which a run cannot "
            "replace; name a new folder"
        )
    if path.exists() and not overwrite:
        raise OutputError(
            f"output folder `{path}` exists; pass --overwrite (overwrite=True) to replace it"
        )
