"""Write files so that a reader never sees half of one, and never write where one must not.

Every output goes through :func:`check_output` before any work (so a command
that cannot write its outputs fails at once, with one line, having written
nothing) and through :func:`atomic_write_bytes` (a temporary file beside the
target, renamed over it). Outputs are regular files only: a directory, a
device, a FIFO or a socket at the path is refused; a symlink is written
through, to its target, which must itself be a regular file or not exist yet.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import MotionFileError

TMP_SUFFIX = ".tmp"
_in_progress: set[str] = set()  # temporary files of this process's unfinished writes


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def output_target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the end of its symlinks."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def check_output(path: str | Path, inputs: Iterable[str | Path | None] = (), folder: bool = False) -> None:
    """Raise :class:`MotionFileError` unless ``path`` can be written as a new or replaced regular
    file (``folder``: a folder, made if missing) that is none of ``inputs``."""
    path = Path(path)
    target = output_target(path)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise MotionFileError(path, f"cannot write here: {e.strerror or e}") from None
    if folder:
        if st is not None and not stat.S_ISDIR(st.st_mode):
            raise MotionFileError(path, "is not a folder (an output folder is needed here)")
        parent = target if st is not None else _existing_parent(target)
    else:
        if st is not None and not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file (a device, FIFO or socket)"
            raise MotionFileError(path, f"refusing to write: the output path is {kind}")
        parent = target.parent if str(target.parent) else Path(".")
        if not parent.is_dir():
            raise MotionFileError(path, f"cannot write: the folder {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise MotionFileError(path, f"cannot write: no permission to create files in {parent}")
    real = os.path.realpath(target)
    for p in inputs:
        if p is not None and os.path.exists(p) and os.path.realpath(p) == real:
            raise MotionFileError(path, "refusing to overwrite an input file")


def _existing_parent(path: Path) -> Path:
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise MotionFileError(path, f"cannot write: {parent} is not a folder")
            return parent
    return Path("/")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside the target, then rename it over the target.

    The folder must exist (outputs are checked before any work; nothing is
    created silently). The file gets the usual permissions (0666 less the
    umask), not the 0600 of a temporary file.
    """
    path = Path(path)
    target = output_target(path)
    if target.exists() and not target.is_file():
        raise MotionFileError(path, "refusing to write: the output path is not a regular file")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=TMP_SUFFIX, dir=target.parent)
    except OSError as e:
        raise MotionFileError(path, f"cannot write: {e.strerror or e}") from None
    _in_progress.add(tmp)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except OSError as e:
        Path(tmp).unlink(missing_ok=True)
        raise MotionFileError(path, f"cannot write: {e.strerror or e}") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    finally:
        _in_progress.discard(tmp)


def discard_partial_writes() -> None:
    """Remove the temporary files of writes still in progress in this process.

    For a signal handler: a process terminated mid-write (a batch worker when
    its pool is shut down) leaves nothing behind.
    """
    for tmp in list(_in_progress):
        Path(tmp).unlink(missing_ok=True)


def stale_partials(folder: str | Path) -> Iterator[tuple[Path, str]]:
    """Temporary files in ``folder`` that unfinished writes left, each with the name it was to become."""
    for tmp in Path(folder).glob(f".*{TMP_SUFFIX}"):
        target = tmp.name[1 : -len(TMP_SUFFIX)].rpartition(".")[0]  # ".<name>.<random>.tmp"
        if target:
            yield tmp, target


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))
