"""Checkpoints of a run: written every ``checkpoint_interval_s``, read back to resume.

Contract: :class:`Checkpointing` is the part of :class:`granflow.dem.runner._Runner` that
writes the complete state to ``OUT/checkpoint/`` (the simulation's arrays and timeseries in
``state_<step>.npz``, the snapshots since the last checkpoint in numbered Parquet chunks, then
``meta.json`` last, all atomic) and reads it back (:meth:`Checkpointing.resume`), refusing a
damaged checkpoint with :class:`CheckpointError` naming the file. Since the kernels are
deterministic and do not depend on how the steps are split into calls, a resumed run is
bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd

from granflow._io import atomic_path, write_json_atomic, write_parquet_atomic
from granflow.config import ConfigError
from granflow.dem.diagnostics import TS_COLUMNS
from granflow.dem.protocol import _result_config
from granflow.dem.simulation import Simulation

CHECKPOINT_DIR = "checkpoint"


class CheckpointError(ConfigError):
    """A checkpoint or run.json of the run directory that cannot be read."""


class Checkpointing:
    """Writing and resuming the checkpoint of a :class:`granflow.dem.runner._Runner` (which
    holds ``cfg``, ``out``, ``ckdir``, ``sim`` and the protocol's bookkeeping)."""

    def resume(self) -> bool:
        meta_path = self.ckdir / "meta.json"
        if not meta_path.exists():
            return False
        meta = self._read_meta(meta_path)
        if meta["config"] != json.loads(json.dumps(_result_config(self.cfg))):
            raise ConfigError(
                f"run directory {str(self.out)!r} holds a checkpoint of a different configuration;"
                " use another --out or delete it"
            )
        d = self._read_state(self.ckdir / str(meta["state"]))
        ts_prep = d.pop("ts_prep")
        ts_prod = d.pop("ts_prod")
        try:
            self.sim = Simulation.from_checkpoint(self.cfg, d, int(meta["mode"]))
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            what = f"not a state this granflow can continue ({exc})"
            raise self._damaged(self.ckdir / str(meta["state"]), what) from None
        self.phase = meta["phase"]
        self.phase_start = int(meta["phase_start"])
        self.ts_prep = [ts_prep] if len(ts_prep) else []
        self.ts_prod = [ts_prod] if len(ts_prod) else []
        self.snap_done = int(meta["snap_done"])
        self.chunks = list(meta["chunks"])
        self.pending = []
        self.info = meta["info"]
        return True

    _META_KEYS = ("config", "state", "mode", "phase", "phase_start", "snap_done", "chunks", "info")

    def _damaged(self, path: Path, what: str) -> CheckpointError:
        return CheckpointError(
            f"{path}: {what}; the checkpoint cannot be resumed: delete {self.ckdir} to start "
            "the run afresh, or use another --out"
        )

    def _read_meta(self, path: Path) -> dict:
        try:
            meta = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise self._damaged(path, f"not readable as JSON ({exc})") from None
        missing = [k for k in self._META_KEYS if not isinstance(meta, dict) or k not in meta]
        if missing:
            raise self._damaged(path, f"keys {missing} missing (expected {list(self._META_KEYS)})")
        for names in meta["chunks"]:
            for name in names:
                if not (self.ckdir / name).is_file():
                    raise self._damaged(self.ckdir / name, "snapshot chunk listed in meta.json "
                                        "is missing")  # fmt: skip
        return meta

    def _read_state(self, path: Path) -> dict:
        if not path.is_file():
            raise self._damaged(path, "state file named by meta.json is missing")
        try:
            with np.load(path) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError) as exc:
            raise self._damaged(path, f"not readable as a NumPy .npz file ({exc})") from None
        missing = [k for k in ("kind", "ts_prep", "ts_prod") if k not in d]
        if missing:
            raise self._damaged(path, f"arrays {missing} missing")
        return d

    def checkpoint(self):
        self.ckdir.mkdir(parents=True, exist_ok=True)
        if self.pending:
            idx = len(self.chunks)
            name_p, name_c = f"particles_{idx:05d}.parquet", f"contacts_{idx:05d}.parquet"
            write_parquet_atomic(pd.concat([p for p, _ in self.pending]), self.ckdir / name_p)
            write_parquet_atomic(pd.concat([c for _, c in self.pending]), self.ckdir / name_c)
            self.chunks.append([name_p, name_c])
            self.pending = []
        d = self.sim.checkpoint_arrays()
        d["ts_prep"] = self._stack(self.ts_prep)
        d["ts_prod"] = self._stack(self.ts_prod)
        self.ts_prep = [d["ts_prep"]] if len(d["ts_prep"]) else []
        self.ts_prod = [d["ts_prod"]] if len(d["ts_prod"]) else []
        name = f"state_{self.sim.step:012d}.npz"
        with atomic_path(self.ckdir / name) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **d)
        meta = {
            "config": _result_config(self.cfg),
            "state": name,
            "mode": int(self.sim.law),
            "phase": self.phase,
            "phase_start": self.phase_start,
            "snap_done": self.snap_done,
            "chunks": self.chunks,
            "info": self.info,
        }
        old = None
        mp = self.ckdir / "meta.json"
        if mp.exists():
            old = json.loads(mp.read_text()).get("state")
        write_json_atomic(mp, meta)
        if old and old != name and (self.ckdir / old).exists():
            os.unlink(self.ckdir / old)

    @staticmethod
    def _stack(rows):
        if not rows:
            return np.zeros((0, len(TS_COLUMNS)))
        return np.concatenate(rows, axis=0)
