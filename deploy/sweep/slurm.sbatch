#!/bin/sh
# A flexsense sweep as a SLURM job array: task K of --array=1-N runs shard K/N
# (deploy/sweep/shard.sh), writing $OUT_DIR/shard_K_of_N.csv.
#
# Submit from the repository root (the tasks run in the submit directory, which must
# be on a file system every node sees), after `cargo build --release`:
#
#   jid=$(sbatch --parsable deploy/sweep/slurm.sbatch)
#   sbatch --dependency=afterok:${jid%%;*} --job-name=flexsense-merge \
#          --cpus-per-task=1 --time=00:10:00 \
#          --wrap 'SHARDS=8 OUT_DIR=sweep-out FLEXSENSE=target/release/flexsense deploy/sweep/merge.sh'
#
# The second job waits for every task to succeed (afterok on the array's id), then
# joins the shards into sweep-out/merged.csv and prints the sweep's summary to
# slurm-<jobid>.out. If a task fails it never starts (squeue: DependencyNeverSatisfied):
# scancel it, resubmit the failed tasks only (`sbatch --array=3,7 deploy/sweep/slurm.sbatch`)
# and submit the merge job again, depending on the new array.
#
# Another size or sweep without editing this file: options on the command line win
# over the #SBATCH lines, and the variables reach the job (sbatch's default
# --export=ALL). SHARDS must equal the array size (N of --array=1-N):
#
#   export SHARDS=32 OUT_DIR=big SCENARIO=scenarios/paper_ivb_stiffness.toml
#   export SWEEP_ARGS='--vary plant.chain.stiffness_nm_per_rad=-30%..+30% --samples 10000 --seed 2'
#   jid=$(sbatch --parsable --array=1-$SHARDS --cpus-per-task=16 deploy/sweep/slurm.sbatch)
#   sbatch --dependency=afterok:${jid%%;*} --cpus-per-task=1 \
#          --wrap 'FLEXSENSE=target/release/flexsense deploy/sweep/merge.sh'
#
# Cores: a shard runs its runs in parallel with rayon, one thread per core it sees,
# so each task uses --cpus-per-task cores; RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK
# below pins that even where the task is not confined to its cores (no cgroup or
# affinity binding), instead of one thread per core of the whole node.
#
#SBATCH --job-name=flexsense-sweep
#SBATCH --array=1-8
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=4
#SBATCH --mem-per-cpu=1G
#SBATCH --time=01:00:00
#SBATCH --output=slurm-%A_%a.out
set -eu

: "${SHARDS:=8}"
: "${OUT_DIR:=sweep-out}"
: "${SCENARIO:=scenarios/paper_ivd_external_torque.toml}"
: "${SWEEP_ARGS:=--vary plant.chain.stiffness_nm_per_rad=-30%..+30% --samples 1000 --seed 1 --seeds 50}"
# The binary: a release build of this repository by default (cargo build --release).
: "${FLEXSENSE:=${SLURM_SUBMIT_DIR:-.}/target/release/flexsense}"
RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
export SHARDS OUT_DIR SCENARIO SWEEP_ARGS FLEXSENSE RAYON_NUM_THREADS

# sbatch runs a copy of this file from its spool directory: find shard.sh from the
# submit directory (or set SWEEP_DIR).
exec "${SWEEP_DIR:-${SLURM_SUBMIT_DIR:-.}/deploy/sweep}/shard.sh"
