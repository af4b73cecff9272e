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
#   python config/profiles/slurm/resources_from_benchmarks.py --survey-run results/survey --write
# (each call keeps the entries of the rules it did not measure). The survey's drive batches
# (survey_drive_<k>, one rule per batch) get default-resources: the script warns if they need more.
# set-threads overrides the rules' `threads:` (config `training.threads`) under this profile:
# regenerate (or edit) it when you change that key.
# BEGIN resources_from_benchmarks
# Generated 2026-12-18 by resources_from_benchmarks.py from the benchmark files of:
#   /tmp/sv_full (configs: config/survey.yaml)
#   /work/main/results (configs: config/config.yaml)
#   /tmp/rp-ci2 (configs: config/config.yaml, config/ci.yaml)
# mem_mb = max(1000, max_rss x 2 + 300, rounded up to 100) x attempt;
# runtime [min] = max(10, ceil(max s / 60 x 3)) x attempt.
# Per rule: measured max wall time s, max RSS MB, CPU time / wall time, jobs measured.
# survey_drive_<k> (one rule per batch of survey drives; default-resources apply): max 2.3 s, 257 MB, cpu/wall 0.93, 7 jobs -> would be mem_mb 1000, runtime 10
set-threads:
  assess: 1
  compare: 1
  figure: 1
  models_manifest: 1
  reconstruct: 1
  report_md: 1
  step_response: 1
  survey_accuracy: 1
  survey_calibrate: 1
  survey_calibration_logs: 1
  survey_figures: 1
  survey_localized: 1
  survey_logs: 1
  survey_model: 1
  survey_repeatability: 1
  survey_table: 1
  survey_training: 1
  table: 1
  test_responses: 1
  test_roads: 1
  train_narx: 1
  train_per_speed: 1
  train_table4: 1
  training_responses: 1
  training_roads: 1
set-resources:
  assess:  # max 125.4 s, 383 MB, cpu/wall 0.81, 10 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  compare:  # max 29.6 s, 347 MB, cpu/wall 0.48, 10 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  figure:  # max 37.2 s, 385 MB, cpu/wall 0.90, 30 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  models_manifest:  # max 5.1 s, 293 MB, cpu/wall 0.69, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  reconstruct:  # max 136.4 s, 452 MB, cpu/wall 0.97, 40 jobs
    mem_mb: 1300*attempt
    runtime: 10*attempt
  report_md:  # max 28.4 s, 340 MB, cpu/wall 0.61, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  step_response:  # max 26.9 s, 326 MB, cpu/wall 0.31, 2 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_accuracy:  # max 2.9 s, 231 MB, cpu/wall 0.87, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_calibrate:  # max 5.1 s, 270 MB, cpu/wall 0.86, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_calibration_logs:  # max 2.0 s, 229 MB, cpu/wall 0.71, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_figures:  # max 3.1 s, 260 MB, cpu/wall 0.96, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_localized:  # max 0.8 s, 136 MB, cpu/wall 0.63, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_logs:  # max 2.1 s, 265 MB, cpu/wall 0.95, 61 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_model:  # max 26.9 s, 730 MB, cpu/wall 0.57, 1 jobs
    mem_mb: 1800*attempt
    runtime: 10*attempt
  survey_repeatability:  # max 0.9 s, 136 MB, cpu/wall 0.56, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_table:  # max 0.9 s, 137 MB, cpu/wall 0.58, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  survey_training:  # max 4.9 s, 280 MB, cpu/wall 0.93, 1 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
  table:  # max 32.3 s, 357 MB, cpu/wall 0.52, 8 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  test_responses:  # max 15.3 s, 363 MB, cpu/wall 0.48, 10 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  test_roads:  # max 14.2 s, 356 MB, cpu/wall 0.90, 10 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  train_narx:  # max 125.8 s, 645 MB, cpu/wall 0.86, 10 jobs
    mem_mb: 1600*attempt
    runtime: 10*attempt
  train_per_speed:  # max 147.4 s, 462 MB, cpu/wall 0.94, 20 jobs
    mem_mb: 1300*attempt
    runtime: 10*attempt
  train_table4:  # max 141.9 s, 778 MB, cpu/wall 0.87, 8 jobs
    mem_mb: 1900*attempt
    runtime: 10*attempt
  training_responses:  # max 12.3 s, 363 MB, cpu/wall 0.89, 10 jobs
    mem_mb: 1100*attempt
    runtime: 10*attempt
  training_roads:  # max 31.6 s, 315 MB, cpu/wall 0.63, 10 jobs
    mem_mb: 1000*attempt
    runtime: 10*attempt
# END resources_from_benchmarks
