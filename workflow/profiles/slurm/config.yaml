# Running on a SLURM cluster (docs/cluster.md):
#   snakemake --profile workflow/profiles/slurm results/reid_metrics.csv
# Needs snakemake-executor-plugin-slurm (in environment.lock). Every job is one sbatch
# submission sized by its rule's threads and resources (mem_mb, runtime in minutes, gpu on
# the training rules); jobs share only the working directory, as Snakemake requires.
# Site settings go on the command line or in your own profile beside this one, e.g.
#   --default-resources slurm_partition=PARTITION slurm_account=ACCOUNT
# On a cluster without slurmdbd (no `sacct`), add
#   --slurm-status-command squeue --slurm-no-account
# and give slurm.conf a MinJobAge of several minutes (scripts/slurm_localhost.sh does).
executor: slurm
jobs: 50                     # jobs queued or running at a time
latency-wait: 60             # seconds to wait for outputs on a shared file system
rerun-incomplete: true       # outputs of jobs that were killed are rebuilt, never trusted
keep-going: true             # a failed session stops its own chain only
printshellcmds: true
show-failed-logs: true
retries: 0                   # a failed job is a fact to look at, not noise to retry
max-status-checks-per-second: 1
# For rules that set none; every rule of the workflow sets its own.
default-resources:
  mem_mb: 2000
  runtime: 30
