#!/bin/bash
# The merge of bake-shards.sbatch's shards into the light maps, previews, manifest and baked
# glTF one bake of all the directions writes ($WORK/out). submit.sh queues it with
# --dependency=afterok on the array, so it runs once every shard has succeeded. No GPU.
#SBATCH --job-name=bundlebake-merge
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
set -euo pipefail
SHARDS=${SHARDS:-4}
WORK=${WORK:?set WORK to a shared folder}
bundlebake merge $(seq -f "$WORK/shards/%g" 0 $((SHARDS - 1))) -o "$WORK/out"
