#!/bin/bash
# SLURM array job: one `amb sweep` shard per array task, then merge.
#
#   jid=$(sbatch --parsable hil/cluster/sweep.sbatch)
#   sbatch --dependency=afterok:$jid --array=0 hil/cluster/sweep.sbatch merge
#
# (--array=0: the merge is one task; without it the merge inherits the
# array of this header and runs 8 times.)
#
# (AMB_CAMPAIGN=drop in the environment of both: a drop campaign.)
#
# SHARDS must equal the number of array tasks (--array=0-(SHARDS-1));
# crates/amb-dynamics/tests/manifests.rs checks that they agree.
#SBATCH --job-name=amb-sweep
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --time=01:00:00
#SBATCH --output=amb-sweep-%A_%a.log
set -euo pipefail

SHARDS=8
# The sweep; every task must run the same one (the merge checks it).
# The seed001 rig's bifurcation diagram over speed (README, "Touchdown
# bearings and nonlinear dynamics"); the config paths are relative to
# AMB_REPO (a checkout on the shared filesystem).
SWEEP=(--system rig --rig configs/rigs/seed001.toml --ctrl configs/controllers/seed001.toml
       --param speed_rpm --from 1500 --to 8000 --steps 261 --coord tdb1_x
       --transient 500 --samples 300 --lyapunov-intervals 1000)
# A drop campaign instead (docs/drop.md), with AMB_CAMPAIGN=drop in the
# environment of both submissions: the same shards and merge.
DROP=(--rig configs/rigs/seed001.toml --ctrl configs/controllers/seed001.toml
      --trip sensor --race-inertia 5e-5 --speeds 800:1800:6 --frictions 0.01:0.61:4
      --max-time 0.5)
# AMB_SWEEP_ARGS or AMB_DROP_ARGS, exported to both submissions, replace
# SWEEP or DROP (the arguments split at white space).
if [ -n "${AMB_SWEEP_ARGS:-}" ]; then read -ra SWEEP <<< "$AMB_SWEEP_ARGS"; fi
if [ -n "${AMB_DROP_ARGS:-}" ]; then read -ra DROP <<< "$AMB_DROP_ARGS"; fi
AMB=${AMB:-amb}                                    # the amb binary (PATH, or set AMB=...)
OUT=${AMB_SWEEP_DIR:-${SLURM_SUBMIT_DIR:-$PWD}/sweep-out}   # on a shared filesystem (absolute)
mkdir -p "$OUT"
cd "${AMB_REPO:-${SLURM_SUBMIT_DIR:-.}}"

if [ "${1:-}" = merge ]; then
    # Dependent step: every shard file, checked and joined into one file.
    files=()
    for ((i = 0; i < SHARDS; i++)); do files+=("$OUT/shard-$i.json"); done
    exec "$AMB" sweep merge "${files[@]}" --out "$OUT/sweep.json" --plot "$OUT"
fi

: "${SLURM_ARRAY_TASK_ID:?run as an array job: sbatch hil/cluster/sweep.sbatch}"
if [ "${AMB_CAMPAIGN:-sweep}" = drop ]; then
    exec "$AMB" drop "${DROP[@]}" \
        --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
        --jobs "${SLURM_CPUS_PER_TASK:-0}" \
        --campaign-out "$OUT/shard-${SLURM_ARRAY_TASK_ID}.json"
fi
exec "$AMB" sweep "${SWEEP[@]}" \
    --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" \
    --jobs "${SLURM_CPUS_PER_TASK:-0}" --no-progress \
    --out "$OUT/shard-${SLURM_ARRAY_TASK_ID}.json"
