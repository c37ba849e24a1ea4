# Coarse graining of each run: `granflow average` (profiles) and `granflow layering`.


rule average:
    input:
        unpack(run_inputs),
    output:
        f"{R}/profiles/V{{V}}_seed{{seed}}.parquet",
    params:
        run=lambda wildcards, input: Path(input.run).parent,
        windows=" ".join(str(w) for w in AVG["windows"]),
        methods=" ".join(AVG["methods"]),
        kernel=AVG["kernel"],
        extra=AVG_EXTRA,
    log:
        f"{R}/logs/average/V{{V}}_seed{{seed}}.log",
    threads: res("average", "threads")
    resources:
        mem_mb=res("average", "mem_mb"),
        runtime=res("average", "runtime"),
    conda:
        "../envs/granflow.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} granflow average {params.run} --window {params.windows}"
        " --method {params.methods} --kernel {params.kernel} --threads {threads} {params.extra}"
        " --out {output}"
        " > {log} 2>&1"


rule layering:
    input:
        unpack(run_inputs),
    output:
        f"{R}/layering/V{{V}}_seed{{seed}}.parquet",
    params:
        run=lambda wildcards, input: Path(input.run).parent,
    log:
        f"{R}/logs/layering/V{{V}}_seed{{seed}}.log",
    threads: res("layering", "threads")
    resources:
        mem_mb=res("layering", "mem_mb"),
        runtime=res("layering", "runtime"),
    conda:
        "../envs/granflow.yaml"
    shell:
        "NUMBA_NUM_THREADS={threads} granflow layering {params.run} --out {output} > {log} 2>&1"
