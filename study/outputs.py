"""Writing output files safely: atomically, never over a file the program did not create, and
with one sentence (a :class:`~study.errors.UserError`) when the disk is full.

A file written with :func:`atomic_write` is either the old file or the complete new one: the data
goes to ``<name>.tmp`` beside it, is fsynced, then renamed over it. On any write error the
temporary file is removed, so nothing partial is left behind as if it were complete.
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from study.errors import UserError

DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def write_error(path: str | os.PathLike[str], err: OSError) -> UserError:
    """The one-sentence error for a failed write of `path`."""
    if err.errno in DISK_FULL:
        return UserError(f"{path}: the disk is full ({os.strerror(err.errno)}) while writing it; "
                         "free some space and rerun the same command (what was finished is kept)")
    return UserError(f"{path}: cannot be written ({err.strerror or err}); check the folder and "
                     "its permissions")


def tmp_path(path: Path) -> Path:
    """The temporary name :func:`atomic_write` uses for `path`."""
    return path.with_name(path.name + ".tmp")


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> None:
    """Write `data` to `path` so that a kill or a full disk leaves the old file or the new one,
    never half of it (text is written as UTF-8 with the newlines given)."""
    path = Path(path)
    tmp = tmp_path(path)
    raw = data.encode("utf-8") if isinstance(data, str) else data
    try:
        with open(tmp, "wb") as f:
            f.write(raw)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        raise write_error(path, err) from None
    except BaseException:  # Ctrl-C between write and rename: no stray temporary file
        tmp.unlink(missing_ok=True)
        raise


def check_output_file(path: str | os.PathLike[str], option: str, force: bool = False,
                      ours: bool = False, create_parent: bool = False) -> Path:
    """Refuse an output file path that cannot or must not be written.

    Its folder must exist (or, with `create_parent`, be creatable), it must not be a folder, and
    an existing file is overwritten only with `force` or when `ours` (the caller recognised it as
    its own earlier output).
    """
    path = Path(path)
    parent = path.parent
    if path.is_dir():
        raise UserError(f"{option} {path} is a folder; pass a file name inside it")
    if create_parent:
        check_output_dir(parent, option)
    elif not parent.is_dir():
        what = "is a file, not a folder" if parent.exists() else "does not exist"
        raise UserError(f"{option} {path}: its folder {parent} {what}; create the folder first "
                        "or choose another path")
    if path.exists() and not (force or ours):
        raise UserError(f"{option} {path} exists; choose another path or pass --force to "
                        "overwrite it")
    return path


def check_output_dir(path: str | os.PathLike[str], option: str) -> Path:
    """Refuse an output folder path that is a file (a missing folder is created by the caller)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path} is a file, not a folder; pass a folder")
    for up in path.parents:
        if up.exists() and not up.is_dir():
            raise UserError(f"{option} {path}: {up} is a file, not a folder; choose another path")
    return path


def is_within(path: str | os.PathLike[str], root: str | os.PathLike[str]) -> bool:
    """True when `path` resolves to `root` or somewhere below it."""
    return Path(path).resolve().is_relative_to(Path(root).resolve())
