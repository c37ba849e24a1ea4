# SLURM profile: every job of the study becomes one sbatch job with the threads (-c), mem_mb
# (--mem) and runtime (-t, minutes) of its step in config['resources'].
#   pip install -e '.[slurm]'            # snakemake-executor-plugin-slurm (2.8 tested)
#   snakemake --workflow-profile workflow/profiles/slurm --default-resources slurm_partition=PART
# What to set (here, uncommented, or on the command line; docs/workflow.md, "On a SLURM cluster"):
# - partition: slurm_partition, unless the cluster has a default partition;
# - account: slurm_account where the cluster requires one. Left unset, the plugin guesses one
#   from sacct and submits without -A when it finds none (--slurm-no-account is accepted but
#   plugin 2.8.0 ignores it);
# - a cluster without accounting (`sacct` says "Slurm accounting storage is disabled"): job
#   states from squeue instead of sacct, `--slurm-status-command squeue` (or below). squeue
#   forgets a finished job MinJobAge seconds after it ends (scontrol show config | grep
#   MinJobAge; the default 300 s is enough): it must exceed the plugin's longest pause between
#   status checks, 180 s, or snakemake waits for that job forever.
executor: slurm
jobs: 30
latency-wait: 60
rerun-incomplete: true   # a cancelled or failed simulation continues from its checkpoint
printshellcmds: true
retries: 1
# default-resources:
#   slurm_partition: "my_partition"
#   slurm_account: "my_account"
# slurm-status-command: squeue            # cluster without accounting
# slurm-init-seconds-before-status-checks: 40   # first status check (s), the plugin's default
