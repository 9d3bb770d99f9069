#!/usr/bin/env bash
# A campaign as a SLURM job array: task K of M runs shard K/M into its own
# directory; a job after the array (afterok) merges them. Submit from the
# repository's root on a cluster whose nodes share it:
#
#   sbatch --array=1-16 scripts/campaign-slurm.sh campaigns/policies.toml runs/c
#   sbatch --dependency=afterok:<array job id> --wrap \
#     'target/release/coordinator campaign merge runs/c-shard-* --out runs/c'
#
# Each task uses the cores SLURM gives it (--cpus-per-task).
#SBATCH --job-name=grounding-campaign
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
set -euo pipefail
file="$1"
out="$2"
k="${SLURM_ARRAY_TASK_ID:?run as an array job: sbatch --array=1-M}"
m="${SLURM_ARRAY_TASK_COUNT:?run as an array job: sbatch --array=1-M}"
# A task restarted by the scheduler goes on where it stopped.
exec target/release/coordinator campaign "$file" --out "$out-shard-$k" --shard "$k/$m" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --resume
