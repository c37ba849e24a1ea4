# The paper's figures per V_top and a summary of the checks, as PNG and PDF under
# results/figures/, registered for `snakemake --report report.html` with a caption each
# (workflow/scripts/figure.py -> granflow.study.pipeline.build_figure).


rule fig_snapshot:
    input:
        run=lambda wildcards: f"{R}/runs/V{wildcards.V}/seed{SEEDS[0]}/run.json",
        particles=lambda wildcards: f"{R}/runs/V{wildcards.V}/seed{SEEDS[0]}/particles.parquet",
    output:
        png=report(
            f"{R}/figures/fig1_snapshot_V{{V}}.png",
            caption="../report/fig1_snapshot.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "1 snapshot", "format": "png"},
        ),
        pdf=report(
            f"{R}/figures/fig1_snapshot_V{{V}}.pdf",
            caption="../report/fig1_snapshot.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "1 snapshot", "format": "pdf"},
        ),
    params:
        name="fig1_snapshot",
        run_dir=lambda wildcards, input: str(Path(input.run).parent),
    log:
        f"{R}/logs/figures/fig1_snapshot_V{{V}}.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"


rule fig_profiles:
    input:
        profiles=f"{R}/tables/profiles.parquet",
    output:
        png=report(
            f"{R}/figures/{{fig}}_V{{V}}.png",
            caption="../report/profile_figure.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "{fig}", "format": "png"},
        ),
        pdf=report(
            f"{R}/figures/{{fig}}_V{{V}}.pdf",
            caption="../report/profile_figure.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "{fig}", "format": "pdf"},
        ),
    wildcard_constraints:
        fig="fig2_velocity_density|fig4_stress|fig5_fluxes|fig6_powers",
    params:
        name=lambda wildcards: wildcards.fig,
    log:
        f"{R}/logs/figures/{{fig}}_V{{V}}.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"


rule fig_energy_scale:
    input:
        profiles=f"{R}/tables/profiles.parquet",
        scale=f"{R}/tables/scale_dependence.parquet",
    output:
        png=report(
            f"{R}/figures/fig3_energy_scale_V{{V}}.png",
            caption="../report/fig3_energy_scale.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "3 energy, scale dependence", "format": "png"},
        ),
        pdf=report(
            f"{R}/figures/fig3_energy_scale_V{{V}}.pdf",
            caption="../report/fig3_energy_scale.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "3 energy, scale dependence", "format": "pdf"},
        ),
    params:
        name="fig3_energy_scale",
    log:
        f"{R}/logs/figures/fig3_energy_scale_V{{V}}.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"


rule fig_layering:
    input:
        layering=f"{R}/tables/layering.parquet",
    output:
        png=report(
            f"{R}/figures/fig7_layering_V{{V}}.png",
            caption="../report/fig7_layering.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "7 layering", "format": "png"},
        ),
        pdf=report(
            f"{R}/figures/fig7_layering_V{{V}}.pdf",
            caption="../report/fig7_layering.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "7 layering", "format": "pdf"},
        ),
    params:
        name="fig7_layering",
    log:
        f"{R}/logs/figures/fig7_layering_V{{V}}.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"


rule checks_summary:
    input:
        checks=f"{R}/tables/dissipation_checks.parquet",
    output:
        png=report(
            f"{R}/figures/checks_summary.png",
            caption="../report/checks_summary.rst",
            category="Checks",
            labels={"figure": "checks summary", "format": "png"},
        ),
        pdf=report(
            f"{R}/figures/checks_summary.pdf",
            caption="../report/checks_summary.rst",
            category="Checks",
            labels={"figure": "checks summary", "format": "pdf"},
        ),
    params:
        name="checks_summary",
    log:
        f"{R}/logs/figures/checks_summary.log",
    threads: res("figures", "threads")
    resources:
        mem_mb=res("figures", "mem_mb"),
        runtime=res("figures", "runtime"),
    conda:
        "../envs/granflow.yaml"
    script:
        "../scripts/figure.py"
