# One DEM run per (V_top, seed): `granflow simulate`, with the configured engine (`engine:
# granflow`, the default, or `lammps`: `--engine lammps --ranks {threads}`, LAMMPS under
# mpirun, the same protocol and run directory; docs/workflow.md#engines).
# The outputs are the run directory's files, not the directory: after a kill, snakemake removes
# only these incomplete files and reruns the job, and the simulator continues from the
# checkpoint it keeps in the same directory (`--rerun-incomplete`, see docs/workflow.md).


rule simulate:
    input:
        # a saved starting state (init_state) is an input: a new one reruns the runs it starts
        state=lambda wildcards: init_state_of(wildcards.V),
    output:
        run=f"{R}/runs/V{{V}}/seed{{seed}}/run.json",
        particles=f"{R}/runs/V{{V}}/seed{{seed}}/particles.parquet",
        contacts=f"{R}/runs/V{{V}}/seed{{seed}}/contacts.parquet",
        timeseries=f"{R}/runs/V{{V}}/seed{{seed}}/timeseries.parquet",
    params:
        out=lambda wildcards, output: Path(output.run).parent,
        sets=simulate_args,
    log:
        f"{R}/logs/simulate/V{{V}}_seed{{seed}}.log",
    threads: res("simulate", "threads")
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/granflow.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} granflow simulate --out {params.out} {params.sets}"
        " > {log} 2>&1"


# The relaxed starting states (docs/workflow.md#relaxed-starting-states): one long run per
# V_top with the study's settings, its snapshots after the relaxation written as a state
# file. The study reads the shipped copies in workflow/states/; `snakemake -j2
# relaxed_states` regenerates them under results/states/ (about an hour at V_top = 100).


rule relaxed_state:
    output:
        f"{R}/states/V{{V}}.parquet",
    params:
        out=lambda wildcards: f"{R}/states/V{wildcards.V}_run",
        sets=relax_sets,
        times=lambda wildcards: " ".join(str(t) for t in RELAX["state_times"]),
    log:
        f"{R}/logs/relaxed_state/V{{V}}.log",
    threads: 2
    resources:
        mem_mb=res("simulate", "mem_mb"),
        runtime=res("simulate", "runtime"),
    conda:
        "../envs/granflow.yaml"
    shell:
        "(NUMBA_NUM_THREADS={threads} granflow simulate --out {params.out} {params.sets} &&"
        " python workflow/scripts/relaxed_state.py {params.out} {output} {params.times})"
        " > {log} 2>&1"


rule relaxed_states:
    input:
        expand(f"{R}/states/V{{V}}.parquet", V=[f"{float(v):g}" for v in RELAX["V_top"]]),
