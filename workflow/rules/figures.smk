# The paper's Figs. 1-7 for each V_top (one job per V_top), the momentum-balance and T^c vs T^c*
# figures (8, 9) and a summary of the checks, as PNG
# and PDF under results/figures/, registered for `snakemake --report report.html` with a caption
# each (workflow/scripts/figure.py -> granflow.study.pipeline.build_figure).


rule figures:
    input:
        run=lambda wildcards: f"{R}/runs/V{wildcards.V}/seed{SEEDS[0]}/run.json",
        particles=lambda wildcards: f"{R}/runs/V{wildcards.V}/seed{SEEDS[0]}/particles.parquet",
        profiles=f"{R}/tables/profiles.parquet",
        scale=f"{R}/tables/scale_dependence.parquet",
        layering=f"{R}/tables/layering.parquet",
        checks=f"{R}/tables/dissipation_checks.parquet",
    output:
        fig1_snapshot_png=report(
            f"{R}/figures/fig1_snapshot_V{{V}}.png",
            caption="../report/fig1_snapshot.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "1 snapshot", "format": "png"},
        ),
        fig1_snapshot_pdf=report(
            f"{R}/figures/fig1_snapshot_V{{V}}.pdf",
            caption="../report/fig1_snapshot.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "1 snapshot", "format": "pdf"},
        ),
        fig2_velocity_density_png=report(
            f"{R}/figures/fig2_velocity_density_V{{V}}.png",
            caption="../report/fig2_velocity_density.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "2 velocity, solid fraction", "format": "png"},
        ),
        fig2_velocity_density_pdf=report(
            f"{R}/figures/fig2_velocity_density_V{{V}}.pdf",
            caption="../report/fig2_velocity_density.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "2 velocity, solid fraction", "format": "pdf"},
        ),
        fig3_energy_scale_png=report(
            f"{R}/figures/fig3_energy_scale_V{{V}}.png",
            caption="../report/fig3_energy_scale.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "3 energy, scale dependence", "format": "png"},
        ),
        fig3_energy_scale_pdf=report(
            f"{R}/figures/fig3_energy_scale_V{{V}}.pdf",
            caption="../report/fig3_energy_scale.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "3 energy, scale dependence", "format": "pdf"},
        ),
        fig4_stress_png=report(
            f"{R}/figures/fig4_stress_V{{V}}.png",
            caption="../report/fig4_stress.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "4 stress", "format": "png"},
        ),
        fig4_stress_pdf=report(
            f"{R}/figures/fig4_stress_V{{V}}.pdf",
            caption="../report/fig4_stress.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "4 stress", "format": "pdf"},
        ),
        fig5_fluxes_png=report(
            f"{R}/figures/fig5_fluxes_V{{V}}.png",
            caption="../report/fig5_fluxes.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "5 fluxes", "format": "png"},
        ),
        fig5_fluxes_pdf=report(
            f"{R}/figures/fig5_fluxes_V{{V}}.pdf",
            caption="../report/fig5_fluxes.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "5 fluxes", "format": "pdf"},
        ),
        fig6_powers_png=report(
            f"{R}/figures/fig6_powers_V{{V}}.png",
            caption="../report/fig6_powers.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "6 stress power, dissipation", "format": "png"},
        ),
        fig6_powers_pdf=report(
            f"{R}/figures/fig6_powers_V{{V}}.pdf",
            caption="../report/fig6_powers.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "6 stress power, dissipation", "format": "pdf"},
        ),
        fig7_layering_png=report(
            f"{R}/figures/fig7_layering_V{{V}}.png",
            caption="../report/fig7_layering.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "7 layering", "format": "png"},
        ),
        fig7_layering_pdf=report(
            f"{R}/figures/fig7_layering_V{{V}}.pdf",
            caption="../report/fig7_layering.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "7 layering", "format": "pdf"},
        ),
        fig8_shear_balance_png=report(
            f"{R}/figures/fig8_shear_balance_V{{V}}.png",
            caption="../report/fig8_shear_balance.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "8 momentum balance, wall forces", "format": "png"},
        ),
        fig8_shear_balance_pdf=report(
            f"{R}/figures/fig8_shear_balance_V{{V}}.pdf",
            caption="../report/fig8_shear_balance.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "8 momentum balance, wall forces", "format": "pdf"},
        ),
        fig9_tc_tcs_png=report(
            f"{R}/figures/fig9_tc_tcs_V{{V}}.png",
            caption="../report/fig9_tc_tcs.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "9 T^c vs T^c*", "format": "png"},
        ),
        fig9_tc_tcs_pdf=report(
            f"{R}/figures/fig9_tc_tcs_V{{V}}.pdf",
            caption="../report/fig9_tc_tcs.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "9 T^c vs T^c*", "format": "pdf"},
        ),
        fig10_cascade_png=report(
            f"{R}/figures/fig10_cascade_V{{V}}.png",
            caption="../report/fig10_cascade.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "10 energy cascade", "format": "png"},
        ),
        fig10_cascade_pdf=report(
            f"{R}/figures/fig10_cascade_V{{V}}.pdf",
            caption="../report/fig10_cascade.rst",
            category="Figures",
            subcategory="V_top = {V}",
            labels={"figure": "10 energy cascade", "format": "pdf"},
        ),
    params:
        names=FIGURES,
        run_dir=lambda wildcards, input: str(Path(input.run).parent),
    log:
        f"{R}/logs/figures/V{{V}}.log",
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
        checks_summary_png=report(
            f"{R}/figures/checks_summary.png",
            caption="../report/checks_summary.rst",
            category="Checks",
            labels={"figure": "checks summary", "format": "png"},
        ),
        checks_summary_pdf=report(
            f"{R}/figures/checks_summary.pdf",
            caption="../report/checks_summary.rst",
            category="Checks",
            labels={"figure": "checks summary", "format": "pdf"},
        ),
    params:
        names=["checks_summary"],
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
