#!/bin/bash
# Queues the shard array and the merge that depends on it:
#   SCENE=/shared/level.gltf WORK=/shared/bake SHARDS=4 deploy/slurm/submit.sh
# SHARDS sets the array's size; the scripts' own --array is their default of 4.
set -euo pipefail
cd "$(dirname "$0")"
SHARDS=${SHARDS:-4}
export SHARDS SCENE WORK
array=$(sbatch --parsable --export=ALL --array=0-$((SHARDS - 1)) bake-shards.sbatch)
sbatch --export=ALL --dependency=afterok:"$array" merge.sbatch
