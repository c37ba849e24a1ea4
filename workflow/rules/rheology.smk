# The rheology study (a config with a `rheology:` section, e.g. workflow/config/rheology.yaml):
# bulk mu(I), nu(I) per run, seed means and local points, the fits, the two figures
# (workflow/scripts/tables.py, figure.py -> granflow.study.pipeline, granflow.study.rheology).


rule rheology_table:
    input:
        series=all_runs("{R}/series/V{V}_seed{seed}.parquet"),
        profiles=all_runs("{R}/profiles/V{V}_seed{seed}.parquet"),
        timeseries=all_runs("{R}/runs/V{V}/seed{seed}/timeseries.parquet"),
    output:
        f"{R}/tables/rheology.parquet",
    params:
        run_dirs=lambda wildcards, input: [str(Path(p).parent) for p in input.timeseries],
    log:
        f"{R}/logs/tables/rheology.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule rheology_fits:
    input:
        table=f"{R}/tables/rheology.parquet",
    output:
        f"{R}/tables/rheology_fits.parquet",
    log:
        f"{R}/logs/tables/rheology_fits.log",
    threads: res("tables", "threads")
    resources:
        mem_mb=res("tables", "mem_mb"),
        runtime=res("tables", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/tables.py"


rule rheology_figures:
    input:
        table=f"{R}/tables/rheology.parquet",
        fits=f"{R}/tables/rheology_fits.parquet",
    output:
        rheology_mu_I_png=report(
            f"{R}/figures/rheology_mu_I.png",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "mu(I)", "format": "png"},
        ),
        rheology_mu_I_pdf=report(
            f"{R}/figures/rheology_mu_I.pdf",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "mu(I)", "format": "pdf"},
        ),
        rheology_nu_I_png=report(
            f"{R}/figures/rheology_nu_I.png",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "nu(I)", "format": "png"},
        ),
        rheology_nu_I_pdf=report(
            f"{R}/figures/rheology_nu_I.pdf",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "nu(I)", "format": "pdf"},
        ),
        rheology_dissipation_I_png=report(
            f"{R}/figures/rheology_dissipation_I.png",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "dissipation shares(I)", "format": "png"},
        ),
        rheology_dissipation_I_pdf=report(
            f"{R}/figures/rheology_dissipation_I.pdf",
            caption="../report/rheology.rst",
            category="Rheology",
            labels={"figure": "dissipation shares(I)", "format": "pdf"},
        ),
    params:
        names=RHEOLOGY_FIGURES,
    log:
        f"{R}/logs/figures/rheology.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"
