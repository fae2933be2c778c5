#!/usr/bin/env bash
# Join the K shard folders of a ceim batch run by scripts/slurm/ceim-batch.sbatch (docs/cluster.md):
#
#   sbatch --dependency=afterok:ARRAY_JOB_ID scripts/slurm/ceim-merge.sbatch K OUT
#
# runs `ceim batch-status OUT` (rows per shard) and `ceim merge OUT/shard-1-of-K ... OUT/shard-K-of-K
# --out OUT/merged` (refused when a run id is missing or doubled, or when the shards are not of
# one batch: parameters, scenario and net content, ceim version). Same CEIM_REPO / CEIM as
# ceim-batch.sbatch.
#SBATCH --job-name=ceim-merge
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
if [ $# -ne 2 ]; then
    echo "usage: sbatch --dependency=afterok:ARRAY_JOB_ID scripts/slurm/ceim-merge.sbatch K OUT" >&2
    exit 2
fi
K=$1
OUT=$2
REPO=${CEIM_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}
CEIM=${CEIM:-$REPO/target/release/ceim}
cd "$REPO"
shards=()
for i in $(seq 1 "$K"); do
    shards+=("$OUT/shard-$i-of-$K")
done
"$CEIM" batch-status "$OUT"
exec "$CEIM" merge "${shards[@]}" --out "$OUT/merged"
