# Snakemake workflow profile: run roadpipe on a Slurm cluster, unchanged.
#
#   pip install -e '.[slurm]'        # snakemake-executor-plugin-slurm
#   snakemake --workflow-profile config/profiles/slurm all
#   # (or --profile config/profiles/slurm; add --configfile config/ci.yaml for the small grid)
#
# Account and partition: none is set here, so the executor plugin guesses your default account
# (sacctmgr) and Slurm uses the cluster's default partition. To choose them, add on the command
# line (this replaces only the `default-resources` below; the per-rule numbers stay):
#   --default-resources slurm_account=myacct slurm_partition=compute mem_mb=1000 runtime=10
# or write them under `default-resources:` in a copy of this file.
# Per-rule resources are in the generated block at the end (see resources_from_benchmarks.py).
executor: slurm
jobs: 100                 # at most 100 jobs queued or running at once
latency-wait: 60          # shared file systems can show a job's outputs late
retries: 1                # one resubmission, with mem_mb and runtime doubled (x attempt)
rerun-incomplete: true
show-failed-logs: true    # a failed job's log is printed in the run's output
printshellcmds: false
# A rule without an entry below (a rule added later) gets these.
default-resources:
  mem_mb: 1000
  runtime: 10
# Measured jobs, generated; regenerate after changing the grid or the code:
#   python config/profiles/slurm/resources_from_benchmarks.py results /tmp/rp-local=config/ci.yaml --write
# set-threads overrides the rules' `threads:` (config `training.threads`) under this profile:
# regenerate (or edit) it when you change that key.
# BEGIN resources_from_benchmarks
# Generated 2026-12-13 by resources_from_benchmarks.py from the benchmark files of:
#   /tmp/rp-local (configs: config/config.yaml, config/ci.yaml)
# mem_mb = max(1000, max_rss x 2, rounded up to 100) x attempt;
# runtime [min] = max(10, ceil(max s / 60 x 3)) x attempt.
# Per rule: measured max wall time s, max RSS MB, CPU time / wall time, jobs measured.
# Not measured (default-resources apply): train_per_speed
set-threads:
  assess: 1
  figure: 1
  reconstruct: 1
  report_md: 1
  step_response: 1
  table: 1
  test_responses: 1
  test_roads: 1
  train_narx: 1
  train_table4: 1
  training_responses: 1
  training_roads: 1
set-resources:
  assess:  # max 24.0 s, 362 MB, cpu/wall 0.73, 5 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  figure:  # max 29.1 s, 392 MB, cpu/wall 0.53, 15 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  reconstruct:  # max 20.3 s, 366 MB, cpu/wall 0.41, 10 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  report_md:  # max 10.5 s, 295 MB, cpu/wall 0.43, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  step_response:  # max 23.8 s, 336 MB, cpu/wall 0.15, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  table:  # max 25.6 s, 357 MB, cpu/wall 0.38, 4 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  test_responses:  # max 24.3 s, 363 MB, cpu/wall 0.30, 5 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  test_roads:  # max 26.7 s, 356 MB, cpu/wall 0.24, 5 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  train_narx:  # max 20.0 s, 373 MB, cpu/wall 0.27, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  train_table4:  # max 21.6 s, 375 MB, cpu/wall 0.32, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  training_responses:  # max 19.6 s, 364 MB, cpu/wall 0.27, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  training_roads:  # max 23.5 s, 356 MB, cpu/wall 0.21, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
# END resources_from_benchmarks
