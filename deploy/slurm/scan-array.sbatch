#!/bin/bash
# A drivespace scan as a Slurm job array, then a merge job that runs once every task is done.
#
#   sbatch --export=ALL,SCAN=scans/mini-cooper-se-4d.toml,OUT=/shared/out/mini-4d \
#          --array=0-15 deploy/slurm/scan-array.sbatch
#
# Each array task evaluates its shard (drivespace reads SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT) and writes OUT/parts/part-<i>-of-<n>.parquet. The first task to
# start submits the merge job with a dependency on the whole array. OUT must be on a file
# system every node sees. A preempted or failed task can be resubmitted as it is: a part
# that is already there and verifies is kept. To resubmit one task alone, give the number of
# shards, which a one-task array cannot tell:
#
#   sbatch --export=ALL,SCAN=...,OUT=...,DRIVESPACE_SHARDS=16 --array=3 deploy/slurm/scan-array.sbatch
#
# (with DRIVESPACE_SHARDS set, task i is shard i of that many; being the first task of its own
# array, the resubmitted task submits a merge job that runs once it ends well). Run `drivespace merge OUT` by hand if the
# merge job was cancelled. Optional: DRIVESPACE (the binary, default `drivespace` on PATH),
# BACKEND (auto, cpu or gpu), LOGDIR (where the merge job logs, default the working folder).
#SBATCH --job-name=drivespace-scan
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --time=01:00:00
#SBATCH --output=drivespace-%A_%a.log
set -euo pipefail
: "${SCAN:?set SCAN to the scan file (sbatch --export=ALL,SCAN=...,OUT=...)}"
: "${OUT:?set OUT to the shared output folder}"
DRIVESPACE="${DRIVESPACE:-drivespace}"

# The merge: once, after every task of this array ended well.
if [ "${SLURM_ARRAY_TASK_ID}" = "${SLURM_ARRAY_TASK_MIN:-0}" ]; then
  sbatch --job-name=drivespace-merge --dependency="afterok:${SLURM_ARRAY_JOB_ID}" \
         --cpus-per-task="${SLURM_CPUS_PER_TASK:-2}" --mem=8G --time=01:00:00 \
         --output="${LOGDIR:-.}/drivespace-merge-%j.log" \
         --wrap="${DRIVESPACE} merge '${OUT}'"
fi

exec "${DRIVESPACE}" scan "${SCAN}" --out "${OUT}" ${BACKEND:+--backend "${BACKEND}"}
