# `snakemake --workflow-profile workflow/profiles/default` is picked up automatically.
cores: 2
printshellcmds: true
rerun-incomplete: true
keep-going: false
latency-wait: 5
