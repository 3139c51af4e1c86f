"""Atomic file writes: every file the package writes goes through :func:`atomic_write`.

A temporary file is written beside the target, flushed to disk and renamed over it with :func:`os.replace`,
so a reader (or a run killed half way) sees the old file or the new one, never a partial one. When the write
fails (a full disk, a killed writer raising, a bad path) the temporary file is removed and the error is
raised again; the old file stays as it was.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, Union

__all__ = [
    "atomic_torch_save",
    "atomic_write",
    "atomic_write_bytes",
    "atomic_write_text",
    "commit_temp",
    "new_temp",
    "remove_stale_temps",
    "temp_pattern",
]

PathLike = Union[str, "os.PathLike[str]"]


def temp_pattern(path: PathLike) -> str:
    """Glob pattern (in ``path``'s folder) of the temporary files :func:`atomic_write` makes for ``path``.

    The temporary name keeps ``path``'s suffix, so writers that choose the format from the file name
    (:func:`cv2.imwrite`, :func:`numpy.savez`, matplotlib) write the right format.

    Example:
        >>> temp_pattern("runs/a/checkpoint.pt")
        '.checkpoint.pt.*.tmp.pt'
    """
    path = Path(path)
    return f".{path.name}.*.tmp{path.suffix}"


def atomic_write(path: PathLike, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path`` atomically.

    Args:
        path: the file to write; its folder is created when missing.
        write: writes the whole content to the path it is given (e.g. ``lambda p: torch.save(obj, p)``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        OSError: the folder cannot be created or the write fails (the temporary file is removed first).

    Example:
        >>> import pathlib, tempfile
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "out.txt"
        >>> _ = atomic_write(target, lambda p: p.write_text("hello"))
        >>> target.read_text(), sorted(q.name for q in target.parent.iterdir())
        ('hello', ['out.txt'])
    """
    path = Path(path)
    tmp = new_temp(path)
    try:
        write(tmp)
        commit_temp(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def new_temp(path: PathLike) -> Path:
    """A new, empty temporary file beside ``path`` (its folder made when missing), named after
    :func:`temp_pattern`: for a writer that streams ``path`` over time; :func:`commit_temp` moves it in place.

    Example:
        >>> import pathlib, tempfile
        >>> target = pathlib.Path(tempfile.mkdtemp()) / "video.avi"
        >>> tmp = new_temp(target)
        >>> tmp.match(temp_pattern(target)), tmp.stat().st_size
        (True, 0)
        >>> _ = tmp.write_bytes(b"frames")
        >>> commit_temp(tmp, target).read_bytes(), tmp.exists()
        (b'frames', False)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    return Path(name)


def commit_temp(tmp: PathLike, path: PathLike) -> Path:
    """Flush the complete temporary file ``tmp`` (from :func:`new_temp`) to disk and rename it to ``path``.

    Raises:
        OSError: the flush or the rename fails (``tmp`` is left for the caller to remove).
    """
    tmp, path = Path(tmp), Path(path)
    with open(tmp, "rb") as handle:
        os.fsync(handle.fileno())
    os.chmod(tmp, _file_mode(path))  # mkstemp makes the file private; keep what a plain write would give
    os.replace(tmp, path)
    return path


def _file_mode(path: Path) -> int:
    """The mode of the file ``path`` replaces, or the default of a new file (``0o666`` less the umask)."""
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        mask = os.umask(0)
        os.umask(mask)
        return 0o666 & ~mask


def atomic_write_text(path: PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda tmp: tmp.write_bytes(data))


def atomic_torch_save(path: PathLike, obj: object) -> Path:
    """:func:`torch.save` ``obj`` to ``path`` atomically, the same bytes for the same ``obj``.

    Saving to a file name would name the records inside the archive after the temporary file, so two saves
    of one object would differ; an open file gives them a fixed prefix.

    Example:
        >>> import pathlib, tempfile, torch
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> a, b = (atomic_torch_save(folder / n, {"w": torch.ones(2)}) for n in ("a.pt", "b.pt"))
        >>> a.read_bytes() == b.read_bytes()
        True
    """
    import torch

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as handle:
            torch.save(obj, handle)

    return atomic_write(path, write)


def remove_stale_temps(path: PathLike) -> list[Path]:
    """Remove the temporary files that interrupted :func:`atomic_write` calls for ``path`` left behind.

    Only call it where no other process is writing ``path`` at the same time (e.g. when a training run
    starts or resumes in its own folder).

    Returns:
        the removed files.

    Example:
        >>> import pathlib, tempfile
        >>> folder = pathlib.Path(tempfile.mkdtemp())
        >>> _ = (folder / ".ckpt.pt.x1.tmp.pt").write_bytes(b"partial")
        >>> [p.name for p in remove_stale_temps(folder / "ckpt.pt")]
        ['.ckpt.pt.x1.tmp.pt']
    """
    path = Path(path)
    if not path.parent.is_dir():
        return []
    removed = []
    for stale in sorted(path.parent.glob(temp_pattern(path))):
        try:
            stale.unlink()
        except FileNotFoundError:  # another cleaner was first
            continue
        removed.append(stale)
    return removed
