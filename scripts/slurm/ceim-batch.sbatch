#!/usr/bin/env bash
# One shard of a ceim Monte Carlo batch, as one task of a Slurm job array (docs/cluster.md).
#
#   sbatch --array=1-K [--cpus-per-task=C] scripts/slurm/ceim-batch.sbatch K OUT SCENARIO --runs N [ceim batch options]
#
# Array task I (SLURM_ARRAY_TASK_ID, 1..K) runs
#   ceim batch SCENARIO --runs N ... --shard I/K --jobs C --resume --out OUT/shard-I-of-K
# K is given on the command line, not taken from the array: a failed task re-submitted alone
# (`sbatch --array=I ...` with the same arguments) is still shard I of K, and `--resume` makes it
# continue its folder (on a fresh folder `--resume` starts it; a folder written with other
# parameters, another scenario content or another ceim version is refused, naming the difference).
# --jobs is the task's CPUs (SLURM_CPUS_PER_TASK, 1 if not asked for; CEIM_JOBS overrides it): do
# not pass --jobs, --shard, --out or --resume yourself.
#
# Submit from the ceim checkout on the shared file system (or set CEIM_REPO): the binary is
# $CEIM_REPO/target/release/ceim (or CEIM), SUMO the checkout's .venv-sumo (or CEIM_SUMO_VENV),
# relative SCENARIO and OUT are relative to the checkout. Exit code: ceim batch's (non-zero when
# the shard could not run or all its runs failed), so `--dependency=afterok` holds the merge back.
#SBATCH --job-name=ceim-batch
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: sbatch --array=1-K scripts/slurm/ceim-batch.sbatch K OUT SCENARIO --runs N [ceim batch options]" >&2
    exit 2
fi
K=$1
OUT=$2
shift 2
I=${SLURM_ARRAY_TASK_ID:?ceim-batch.sbatch: not an array task; submit with sbatch --array=1-K}
REPO=${CEIM_REPO:-${SLURM_SUBMIT_DIR:-$PWD}}
CEIM=${CEIM:-$REPO/target/release/ceim}
cd "$REPO"
if [ ! -x "$CEIM" ]; then
    echo "ceim-batch.sbatch: no ceim binary at $CEIM: run 'cargo build --release --bin ceim' in $REPO, or set CEIM" >&2
    exit 2
fi
if [ -z "${CEIM_SUMO_VENV:-}" ] && [ -d "$REPO/.venv-sumo" ]; then
    export CEIM_SUMO_VENV="$REPO/.venv-sumo"
fi
JOBS=${CEIM_JOBS:-${SLURM_CPUS_PER_TASK:-1}}
echo "ceim-batch.sbatch: shard $I/$K (job ${SLURM_ARRAY_JOB_ID:-?}_$I) on $(hostname) with --jobs $JOBS -> $OUT/shard-$I-of-$K"
exec "$CEIM" batch "$@" --shard "$I/$K" --jobs "$JOBS" --resume --out "$OUT/shard-$I-of-$K"
