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
#   /tmp/rp-head-local (configs: config/config.yaml, config/ci.yaml)
#   = the CI grid run locally (-j2) at commit 59d159a, on the 2-core CI machine (shared with
#   other work at the time: wall times are on the high side). No full-grid (results/) run had
#   benchmark files yet; rerun with `results` once one has.
# mem_mb = max(1000, max_rss x 2 + 300, rounded up to 100) x attempt;
# runtime [min] = max(10, ceil(max s / 60 x 3)) x attempt.
# Per rule: measured max wall time s, max RSS MB, CPU time / wall time, jobs measured.
set-threads:
  assess: 1
  compare: 1
  figure: 1
  models_manifest: 1
  reconstruct: 1
  report_md: 1
  step_response: 1
  table: 1
  test_responses: 1
  test_roads: 1
  train_narx: 1
  train_per_speed: 1
  train_table4: 1
  training_responses: 1
  training_roads: 1
set-resources:
  assess:  # max 13.2 s, 362 MB, cpu/wall 0.74, 5 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  compare:  # max 14.9 s, 393 MB, cpu/wall 0.60, 5 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  figure:  # max 16.9 s, 397 MB, cpu/wall 0.64, 15 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  models_manifest:  # max 7.2 s, 293 MB, cpu/wall 0.42, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  reconstruct:  # max 11.1 s, 365 MB, cpu/wall 0.53, 20 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  report_md:  # max 9.2 s, 359 MB, cpu/wall 0.67, 1 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  step_response:  # max 10.0 s, 372 MB, cpu/wall 0.47, 1 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  table:  # max 9.9 s, 356 MB, cpu/wall 0.48, 4 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  test_responses:  # max 10.5 s, 363 MB, cpu/wall 0.49, 5 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  test_roads:  # max 9.7 s, 356 MB, cpu/wall 0.52, 5 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  train_narx:  # max 10.4 s, 373 MB, cpu/wall 0.45, 2 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  train_per_speed:  # max 10.1 s, 373 MB, cpu/wall 0.47, 4 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  train_table4:  # max 10.5 s, 378 MB, cpu/wall 0.47, 2 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  training_responses:  # max 10.4 s, 364 MB, cpu/wall 0.52, 2 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  training_roads:  # max 9.5 s, 356 MB, cpu/wall 0.52, 2 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
# END resources_from_benchmarks
