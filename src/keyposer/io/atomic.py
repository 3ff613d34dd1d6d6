"""Write files so that a reader never sees half of one."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

TMP_SUFFIX = ".tmp"
_in_progress: set[str] = set()  # temporary files of this process's unfinished writes


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it over ``path``.

    The file gets the usual permissions (0666 less the umask), not the 0600 of
    a temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TMP_SUFFIX, dir=path.parent)
    _in_progress.add(tmp)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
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
