"""Atomic file output: write to a temporary name in the same directory, then rename.

A killed process therefore never leaves a truncated file under the final name. The file gets
the permissions of a file created the ordinary way (``0o666`` minus the umask), not the
owner-only mode of :func:`tempfile.mkstemp`, so results stay readable by a group on a shared
cluster.

Output paths are checked before any work (:func:`check_output_file`,
:func:`check_output_dir`): an empty path, a directory where a file is expected (or the
reverse, and a file path written with a trailing ``/``), a path that exists but is not a
regular file (a device such as ``/dev/null``, a FIFO, a socket: renaming onto it would replace
it), a location that cannot be written (probed by creating a temporary file, so a read-only
file system is caught even for root) and a file that is one of the command's inputs (the same
file, also through a link) raise :class:`OutputPathError` naming the option and the path.

Outputs of several files are staged so that a failure (a full disk, an exception, a kill)
leaves nothing that looks like output: :func:`staged_files` writes every file under a
temporary name and renames them in order (the file that marks completeness last),
:func:`staged_dir` writes into a temporary sibling directory and moves it into place.
:class:`DirectoryLock` (``fcntl.flock`` on a file in the directory) keeps a second writer out
of a directory in use (:class:`OutputInUseError`).
"""

import json
import os
import shutil
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that is empty, of the wrong type, not writable, or one of the inputs."""


class OutputInUseError(OutputPathError):
    """An output directory locked by another process (:class:`DirectoryLock`)."""


_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def _special_kind(path: Path) -> str | None:
    """What an existing ``path`` is when it is not a regular file (links followed), else None."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(directory: Path, option: str, path) -> None:
    """Create and remove a temporary file in ``directory``; OutputPathError if that fails."""
    if not directory.is_dir():
        kind = _special_kind(directory) or "a file"
        raise OutputPathError(
            f"{option} {str(path)!r}: {str(directory)!r} is {kind}, expected a directory there"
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
    kind = _special_kind(p)
    if kind == "a directory":
        raise OutputPathError(f"{option} {str(path)!r} is a directory, expected a file path")
    if kind:
        raise OutputPathError(
            f"{option} {str(path)!r} is {kind}, not a regular file: writing the output would "
            "replace it; expected a path of a regular file (new or existing)"
        )
    if str(path).endswith(("/", os.sep)) or os.path.basename(str(path)) in (".", ".."):
        end = "/" if str(path).endswith(("/", os.sep)) else os.path.basename(str(path))
        raise OutputPathError(
            f"{option} {str(path)!r} ends with {end!r}, which names a directory; expected a "
            f"file path (without the trailing {end!r})"
        )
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
        kind = _special_kind(p) or "an existing file"
        raise OutputPathError(
            f"{option} {str(path)!r} is {kind}, expected a directory (new or existing)"
        )
    _probe_writable(_nearest_existing(p), option, path)
    return p


def _umask() -> int:
    """The process umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _default_mode() -> int:
    """``0o666`` minus the process umask."""
    return 0o666 & ~_umask()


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


@contextmanager
def staged_files(paths):
    """Yield ``{path: temporary path}`` for files to write together; on success rename every
    temporary onto its path in the order given (put the file that marks the output complete
    last), on an exception remove every temporary: the paths are left as they were."""
    paths = [Path(p) for p in paths]
    tmps = {}
    try:
        for path in paths:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            os.close(fd)
            tmps[path] = Path(tmp)
        yield dict(tmps)
        for path in paths:
            os.chmod(tmps[path], _default_mode())
            os.replace(tmps.pop(path), path)
    finally:
        for tmp in tmps.values():
            if os.path.lexists(tmp):
                os.unlink(tmp)


@contextmanager
def staged_dir(path):
    """Yield a new temporary directory next to ``path`` to write into; on success it becomes
    ``path`` (a rename; into an existing ``path`` its files are moved one by one), on an
    exception it is removed: a failure leaves ``path`` as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())
        if not path.exists():
            os.rename(tmp, path)
            return
        files = sorted(tmp.iterdir())
        for f in files:  # checked before the first move, so that none is moved
            kind = _special_kind(path / f.name)
            if kind:
                raise OutputPathError(
                    f"{str(path / f.name)!r} is {kind}: the output file {f.name!r} cannot "
                    f"replace it; expected {str(path)!r} without it, or another directory"
                )
        for f in files:
            os.replace(f, path / f.name)
        tmp.rmdir()
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


class DirectoryLock:
    """``with DirectoryLock(directory, option)``: an exclusive ``fcntl.flock`` on
    ``directory/.granflow.lock`` (holding the owner's pid) for one writer at a time; a second
    one gets :class:`OutputInUseError` at once. The lock file is removed on release (a file
    removed between another process's open and lock is detected and opened again)."""

    NAME = ".granflow.lock"

    def __init__(self, directory, option: str = "--out"):
        self.directory = Path(directory)
        self.path = self.directory / self.NAME
        self.option = option
        self.fd = None

    def __enter__(self):
        import fcntl

        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise OutputPathError(
                    f"{self.option} {str(self.directory)!r}: cannot open its lock file "
                    f"{str(self.path)!r} ({exc.strerror}); expected a regular file of that name, "
                    "or none"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.read(fd, 64).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise OutputInUseError(
                    f"{self.option} {str(self.directory)!r} is in use: another process (pid "
                    f"{holder}) holds its lock {str(self.path)!r}; expected one writer at a "
                    "time: wait until it ends, or use another directory"
                ) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the previous holder removed the file: lock the new one
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def __exit__(self, *exc):
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None
        return False
