"""Checkpoints of a run: arrays and the protocol state, saved and loaded back.

Contract: :func:`save` writes a checkpoint into ``ckdir`` (``OUT/checkpoint/``, the run
directory's :data:`CHECKPOINT_DIR`): the snapshots given as a new numbered pair of Parquet
chunks (particles, contacts), the arrays in ``state_<step>.npz``, then ``meta.json`` last (the
result configuration, the state file, the chunks, the protocol state: any JSON object), all
atomic; the previous state file is removed once the new meta.json names the new one.
:func:`load` reads it back as a :class:`Checkpoint`, refusing a checkpoint of another
configuration (:class:`granflow.config.ConfigError`) and a damaged one
(:class:`CheckpointError`, naming the file). What the arrays and the protocol state mean is
the caller's (:mod:`granflow.dem.runner`); nothing here imports the DEM.
"""

from __future__ import annotations

import json
import os
from collections import namedtuple
from pathlib import Path

import numpy as np
import pandas as pd

from granflow._io import atomic_path, write_json_atomic, write_parquet_atomic
from granflow.config import ConfigError, with_added_defaults

CHECKPOINT_DIR = "checkpoint"
META = "meta.json"
#: the keys of meta.json
META_KEYS = ("config", "state", "chunks", "protocol")

#: a loaded checkpoint: the arrays (name -> ndarray), the protocol state, the snapshot chunks
#: (pairs of file names, oldest first) and the state file (for messages)
Checkpoint = namedtuple("Checkpoint", "arrays protocol chunks state_path")


class CheckpointError(ConfigError):
    """A checkpoint or run.json of the run directory that cannot be read."""


def damaged(ckdir: Path, path: Path, what: str) -> CheckpointError:
    """The error for a file ``path`` of the checkpoint in ``ckdir`` that cannot be used."""
    return CheckpointError(
        f"{path}: {what}; the checkpoint cannot be resumed: delete {ckdir} to start the run "
        "afresh, or use another --out"
    )


def _json(obj):
    """``obj`` as it reads back from JSON (tuples become lists, ...)."""
    return json.loads(json.dumps(obj))


def save(ckdir: Path, config: dict, arrays: dict, protocol: dict, *, step: int, chunks: list,
         snapshots: list) -> list:  # fmt: skip
    """Write a checkpoint (module docstring) and return its snapshot chunks.

    Parameters
    ----------
    config : dict
        The configuration the checkpoint belongs to (:func:`load` refuses another).
    arrays : dict of ndarray
        Saved in ``state_<step>.npz``.
    protocol : dict
        The protocol state (JSON).
    chunks : list of [str, str]
        The snapshot chunks already in ``ckdir``.
    snapshots : list of (DataFrame, DataFrame)
        Snapshots (particles, contacts) since the last checkpoint: one new chunk after
        ``chunks`` (none if empty).
    """
    ckdir.mkdir(parents=True, exist_ok=True)
    chunks = list(chunks)
    if snapshots:
        idx = len(chunks)
        name_p, name_c = f"particles_{idx:05d}.parquet", f"contacts_{idx:05d}.parquet"
        write_parquet_atomic(pd.concat([p for p, _ in snapshots]), ckdir / name_p)
        write_parquet_atomic(pd.concat([c for _, c in snapshots]), ckdir / name_c)
        chunks.append([name_p, name_c])
    name = f"state_{step:012d}.npz"
    with atomic_path(ckdir / name) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    meta = {"config": config, "state": name, "chunks": chunks, "protocol": protocol}
    old = None
    mp = ckdir / META
    if mp.exists():
        old = json.loads(mp.read_text()).get("state")
    write_json_atomic(mp, meta)
    if old and old != name and (ckdir / old).exists():
        os.unlink(ckdir / old)
    return chunks


def load(ckdir: Path, config: dict, arrays: tuple = ()) -> Checkpoint | None:
    """The checkpoint in ``ckdir`` (None if there is none, i.e. no meta.json).

    Raises :class:`granflow.config.ConfigError` if it belongs to another ``config``, and
    :class:`CheckpointError` naming the file if meta.json, the state file, one of the arrays
    named in ``arrays`` or a snapshot chunk is missing or unreadable."""
    meta_path = ckdir / META
    if not meta_path.exists():
        return None
    meta = _read_meta(ckdir, meta_path)
    if _json(with_added_defaults(meta["config"], config)) != _json(config):
        raise ConfigError(
            f"run directory {str(ckdir.parent)!r} holds a checkpoint of a different "
            "configuration; use another --out or delete it"
        )
    path = ckdir / str(meta["state"])
    return Checkpoint(_read_state(ckdir, path, arrays), meta["protocol"], list(meta["chunks"]),
                      path)  # fmt: skip


def _read_meta(ckdir: Path, path: Path) -> dict:
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise damaged(ckdir, path, f"not readable as JSON ({exc})") from None
    missing = [k for k in META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise damaged(ckdir, path, f"keys {missing} missing (expected {list(META_KEYS)})")
    for names in meta["chunks"]:
        for name in names:
            if not (ckdir / name).is_file():
                raise damaged(ckdir, ckdir / name, "snapshot chunk listed in meta.json is "
                              "missing")  # fmt: skip
    return meta


def _read_state(ckdir: Path, path: Path, required: tuple) -> dict:
    if not path.is_file():
        raise damaged(ckdir, path, "state file named by meta.json is missing")
    try:
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise damaged(ckdir, path, f"not readable as a NumPy .npz file ({exc})") from None
    missing = [k for k in required if k not in d]
    if missing:
        raise damaged(ckdir, path, f"arrays {missing} missing")
    return d
