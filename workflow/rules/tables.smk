# The study tables under results/tables/ and the per-run region series under results/series/
# (workflow/scripts/tables.py -> granflow.study.pipeline).


rule profiles_table:
    input:
        profiles=all_runs("{R}/profiles/V{V}_seed{seed}.parquet"),
        particles=all_runs("{R}/runs/V{V}/seed{seed}/particles.parquet"),
    output:
        f"{R}/tables/profiles.parquet",
    params:
        run_dirs=lambda wildcards, input: [str(Path(p).parent) for p in input.particles],
    log:
        f"{R}/logs/tables/profiles.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule scale_dependence:
    input:
        profiles=f"{R}/tables/profiles.parquet",
    output:
        f"{R}/tables/scale_dependence.parquet",
    log:
        f"{R}/logs/tables/scale_dependence.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule region_series:
    input:
        unpack(run_inputs),
        profile=f"{R}/profiles/V{{V}}_seed{{seed}}.parquet",
    output:
        f"{R}/series/V{{V}}_seed{{seed}}.parquet",
    params:
        run_dir=lambda wildcards, input: str(Path(input.run).parent),
    log:
        f"{R}/logs/series/V{{V}}_seed{{seed}}.log",
    threads: res("average", "threads")
    resources:
        mem_mb=res("average", "mem_mb"),
        runtime=res("average", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule dissipation_checks:
    input:
        profiles=f"{R}/tables/profiles.parquet",
        series=all_runs("{R}/series/V{V}_seed{seed}.parquet"),
        timeseries=all_runs("{R}/runs/V{V}/seed{seed}/timeseries.parquet"),
        run=all_runs("{R}/runs/V{V}/seed{seed}/run.json"),
    output:
        f"{R}/tables/dissipation_checks.parquet",
    params:
        run_dirs=lambda wildcards, input: [str(Path(p).parent) for p in input.run],
    log:
        f"{R}/logs/tables/dissipation_checks.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule layering_table:
    input:
        layering=all_runs("{R}/layering/V{V}_seed{seed}.parquet"),
        particles=all_runs("{R}/runs/V{V}/seed{seed}/particles.parquet"),
    output:
        f"{R}/tables/layering.parquet",
    params:
        run_dirs=lambda wildcards, input: [str(Path(p).parent) for p in input.particles],
    log:
        f"{R}/logs/tables/layering.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"
