"""Atomic file output: write to a temporary name in the same directory, then rename.

A killed process therefore never leaves a truncated file under the final name. The file gets
the permissions of a file created the ordinary way (``0o666`` minus the umask), not the
owner-only mode of :func:`tempfile.mkstemp`, so results stay readable by a group on a shared
cluster.

Output paths are checked before any work (:func:`check_output_file`,
:func:`check_output_dir`): an empty path, a directory where a file is expected (or the
reverse), a location that cannot be written (probed by creating a temporary file, so a
read-only file system is caught even for root) and a file that is one of the command's inputs
(the same file, also through a link) raise :class:`OutputPathError` naming the option and the
path.
"""

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that is empty, of the wrong type, not writable, or one of the inputs."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(directory: Path, option: str, path) -> None:
    """Create and remove a temporary file in ``directory``; OutputPathError if that fails."""
    if not directory.is_dir():
        raise OutputPathError(
            f"{option} {str(path)!r}: {str(directory)!r} is a file, expected a directory there"
        )
    try:
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as exc:
        raise OutputPathError(
            f"{option} {str(path)!r}: cannot write in {str(directory)!r} ({exc.strerror}); "
            "expected a writable location"
        ) from None


def _nonempty(path, option: str) -> Path:
    if path is None or not str(path).strip():
        raise OutputPathError(f"{option} is empty: expected a path")
    return Path(path)


def check_output_file(path, option: str = "--out", protect=()) -> Path:
    """Refuse, before any work, an output file that cannot be written or would destroy an input.

    Parameters
    ----------
    path : str or Path
        The output file.
    option : str
        How the user gave it (for the message), e.g. ``"--out"``.
    protect : iterable of paths
        Input files and directories: ``path`` may not be one of the files, nor any existing
        file inside one of the directories, nor one of the directories.
    """
    p = _nonempty(path, option)
    if p.is_dir():
        raise OutputPathError(f"{option} {str(path)!r} is a directory, expected a file path")
    for inp in protect:
        inp = Path(inp)
        others = [inp]
        if inp.is_dir():
            others += [f for f in inp.iterdir() if f.is_file()]
        for f in others:
            if p.exists() and f.exists() and os.path.samefile(p, f):
                raise OutputPathError(
                    f"{option} {str(path)!r} is the input {str(f)!r}: writing it would destroy "
                    "the input; expected a path outside the input files"
                )
    _probe_writable(_nearest_existing(p.parent if str(p.parent) else Path(".")), option, path)
    return p


def check_output_dir(path, option: str = "--out") -> Path:
    """Refuse, before any work, an output directory that is a file or cannot be written."""
    p = _nonempty(path, option)
    if p.exists() and not p.is_dir():
        raise OutputPathError(
            f"{option} {str(path)!r} is an existing file, expected a directory (new or existing)"
        )
    _probe_writable(_nearest_existing(p), option, path)
    return p


def _default_mode() -> int:
    """``0o666`` minus the process umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def atomic_path(path):
    """Yield a temporary path next to ``path``; on success rename it onto ``path``.

    On an exception the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, _default_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json_atomic(path, obj) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(obj, indent=2, sort_keys=False, default=str) + "\n")


def write_parquet_atomic(df, path) -> None:
    """Write a pandas DataFrame to Parquet atomically (pyarrow engine, no index)."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, engine="pyarrow", index=False)
