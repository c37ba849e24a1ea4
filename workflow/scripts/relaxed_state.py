"""Write the snapshots of a relaxation run nearest the given times as a state file.

    python workflow/scripts/relaxed_state.py RUN_DIR OUT.parquet T1 [T2 ...]

The state file (granflow.dem.setup.write_states) carries its provenance: the run's
configuration, commit, the snapshot times and the run's production drift test.
"""

import sys
from pathlib import Path

import numpy as np

from granflow import schema
from granflow.dem.setup import write_states
from granflow.rundir import read_columns, read_params


def main(argv):
    run, out, *times = argv
    run = Path(run)
    meta = read_params(run)
    parts = read_columns(run, schema.PARTICLES)
    snap_t = parts.groupby("snapshot")["t"].first()
    # times are counted from the start of the production
    t0 = meta["production"]["t_start"]
    picks = sorted({int(snap_t.index[np.argmin(np.abs(snap_t.to_numpy() - t0 - float(t)))])
                    for t in times})  # fmt: skip
    provenance = {
        "run": str(run),
        "git_commit": meta.get("git_commit"),
        "parameters": meta["parameters"],
        "production_t_start": t0,
        "snapshot_times": [float(snap_t[s]) for s in picks],
        "production_drift": meta["production"].get("drift"),
    }
    write_states(parts, picks, out, L_x=meta["L_x"], provenance=provenance)
    print(f"{out}: snapshots {picks} at t = {provenance['snapshot_times']}")


if __name__ == "__main__":
    main(sys.argv[1:])
