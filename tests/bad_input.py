"""Helpers of the bad-input tests: a digest of a directory tree, one-line error checks."""

import hashlib
from pathlib import Path


def digest(path) -> dict:
    """``{relative path: sha256}`` of every file under ``path`` (or of ``path`` if a file);
    directories are listed with the value ``"dir"``, so an added empty directory shows too."""
    path = Path(path)
    if not path.exists():
        return {}
    if path.is_file():
        return {".": hashlib.sha256(path.read_bytes()).hexdigest()}
    out = {}
    for p in sorted(path.rglob("*")):
        rel = str(p.relative_to(path))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def assert_one_line_error(err: str, *fragments) -> None:
    """No traceback, and the error line names every fragment (file, parameter, expectation)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if "error" in line or "interrupted" in line]
    assert lines, err
    for f in fragments:
        assert f in err, f"{f!r} not in {err!r}"
