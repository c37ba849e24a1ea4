# One DEM run per (V_top, seed): `granflow simulate`.
# The outputs are the run directory's files, not the directory: after a kill, snakemake removes
# only these incomplete files and reruns the job, and the simulator continues from the
# checkpoint it keeps in the same directory (`--rerun-incomplete`, see docs/workflow.md).


rule simulate:
    output:
        run=f"{R}/runs/V{{V}}/seed{{seed}}/run.json",
        particles=f"{R}/runs/V{{V}}/seed{{seed}}/particles.parquet",
        contacts=f"{R}/runs/V{{V}}/seed{{seed}}/contacts.parquet",
        timeseries=f"{R}/runs/V{{V}}/seed{{seed}}/timeseries.parquet",
    params:
        out=lambda wildcards, output: Path(output.run).parent,
        sets=simulate_sets,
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
