#!/bin/bash
# A bundlebake bake split into shards as a Slurm job array: one task per shard, the shard
# index from SLURM_ARRAY_TASK_ID. Submit it with submit.sh, which queues the merge after it.
#
# Assumes: bundlebake on the PATH of every node (scripts/setup-debian.sh on Debian 12, or
# `cargo install --path .` after it) with a Vulkan driver, and SCENE and WORK on a file
# system every node sees.
#SBATCH --job-name=bundlebake-shards
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --gpus-per-task=1
#SBATCH --time=04:00:00
set -euo pipefail
SHARDS=${SHARDS:-4}
SCENE=${SCENE:?set SCENE to the scene file}
WORK=${WORK:?set WORK to a shared folder}
bundlebake bake "$SCENE" -o "$WORK/shards/$SLURM_ARRAY_TASK_ID" --directions 4096 --shard "$SLURM_ARRAY_TASK_ID/$SHARDS"
