# Use with `snakemake --workflow-profile workflow/profiles/default` (2 cores).
cores: 2
printshellcmds: true
rerun-incomplete: true
keep-going: false
latency-wait: 5
