# SLURM profile (needs `pip install -e '.[slurm]'`, i.e. snakemake-executor-plugin-slurm):
#   snakemake --workflow-profile workflow/profiles/slurm
# Each job is one sbatch job with the rule's threads, mem_mb and runtime (minutes) from
# config['resources']. Set your account and partition here (uncomment) or on the command line
# with --default-resources slurm_account=ACC slurm_partition=PART.
executor: slurm
jobs: 30
latency-wait: 60
rerun-incomplete: true
printshellcmds: true
retries: 1
# default-resources:
#   slurm_account: "my_account"
#   slurm_partition: "my_partition"
