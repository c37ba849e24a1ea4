"""What ``granflow simulate --out DIR`` finds in ``DIR`` before it writes there.

:func:`existing_run` is called by :func:`granflow.dem.runner.run` before any work and again
once the directory is locked (:class:`granflow._io.DirectoryLock`): it returns True when
``DIR`` holds the complete run of the same configuration (nothing to do), False when the run
may start or resume there (``DIR`` missing, empty, or holding only what a run of granflow
writes: its checkpoint, its own files without run.json after an interrupted job), and refuses
everything else without touching it: a directory of other files
(:class:`granflow._io.OutputPathError`), a damaged run.json or one of the wrong types, and a
complete run of another configuration (:class:`granflow.config.ConfigError`).
"""

from __future__ import annotations

import json
from pathlib import Path

from granflow import schema
from granflow._io import DirectoryLock, OutputPathError
from granflow.config import ConfigError
from granflow.dem.checkpoint import CHECKPOINT_DIR, CheckpointError
from granflow.dem.protocol import PREP_TIMESERIES, _result_config

#: the entries a run of granflow writes into its directory
RUN_ENTRIES = (schema.RUN_JSON, schema.PARTICLES, schema.CONTACTS, schema.TIMESERIES,
               PREP_TIMESERIES, CHECKPOINT_DIR, DirectoryLock.NAME)  # fmt: skip


def _is_run_entry(p: Path) -> bool:
    if p.name == CHECKPOINT_DIR:
        return p.is_dir()
    # the temporary names of granflow._io (a write killed before its rename)
    return p.name in RUN_ENTRIES or (p.name.startswith(".") and p.name.endswith(".tmp"))


def _damaged(rj: Path, problem: str) -> ConfigError:
    return CheckpointError(
        f"{rj}: {problem}; expected the run.json of a complete run: use another --out, or "
        "remove the damaged run.json"
    )


def existing_run(out: Path, cfg: dict) -> bool:
    """True if ``out`` holds the complete run of ``cfg``; False if a run may be written there;
    an error naming the directory or file otherwise (see the module doc)."""
    if not out.is_dir():
        return False
    rj = out / schema.RUN_JSON
    if not rj.exists():
        foreign = sorted(p.name for p in out.iterdir() if not _is_run_entry(p))
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise OutputPathError(
                f"--out {str(out)!r} holds {foreign[0]!r}{more}, which a run of granflow does "
                f"not write, and no run.json or {CHECKPOINT_DIR}/; expected a new or empty "
                "directory or a run directory of granflow (nothing was changed): use another "
                "--out"
            )
        return False
    try:
        done = json.loads(rj.read_text())
    except (OSError, ValueError) as exc:
        raise _damaged(rj, f"not readable as JSON ({exc})") from None
    if not isinstance(done, dict):
        raise _damaged(rj, "not a JSON object")
    for key, types, expected in (("complete", bool, "true or false"),
                                 ("parameters", dict, "an object of parameters")):  # fmt: skip
        if not isinstance(done.get(key), types):
            raise _damaged(rj, f"key {key!r} = {done.get(key)!r}, expected {expected}")
    if not done["complete"]:  # granflow writes run.json last, with complete = true
        raise _damaged(rj, "key 'complete' = false, which no run of granflow writes")
    if _result_config(done["parameters"]) == json.loads(json.dumps(_result_config(cfg))):
        return True
    raise ConfigError(
        f"run directory {str(out)!r} already holds a run of another configuration; "
        "use another --out"
    )
