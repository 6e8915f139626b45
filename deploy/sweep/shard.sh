#!/bin/sh
# Run one shard of a `flexsense sweep` as one task of a job array.
#
#   shard.sh [--shards N] [--out-dir DIR] [--] [SCENARIO [SWEEP_ARG...]]
#
# The task's index comes from the scheduler; exactly one of these must be set:
#   SLURM_ARRAY_TASK_ID   SLURM job array, 1-BASED: submit with --array=1-N;
#                         task K runs --shard K/N (0 or N+1 is refused).
#   JOB_COMPLETION_INDEX  Kubernetes Indexed Job, 0-based (completions: N);
#                         index I runs --shard (I+1)/N.
#
# Settings (an argument wins over its variable):
#   SHARDS      --shards N     the number of shards N (the array size, the Job's completions)
#   OUT_DIR     --out-dir DIR  the shard is written to DIR/shard_K_of_N.csv (created if needed)
#   SCENARIO    SCENARIO       the scenario file (first argument not starting with '-')
#   SWEEP_ARGS  SWEEP_ARG...   the sweep's arguments, e.g. "--vary FIELD=-30%..+30%
#                              --samples 1000 --seed 1 --seeds 50"; the variable is split
#                              on whitespace without glob expansion. The same for every
#                              shard; without --shard and --out, which this script sets.
#   FLEXSENSE   the flexsense binary (default: flexsense on PATH)
#   RAYON_NUM_THREADS  threads of this shard (default: SLURM_CPUS_PER_TASK when set,
#                      else every core the process may use)
#
# The command it runs (stdout is the shard's summary):
#   $FLEXSENSE sweep SCENARIO SWEEP_ARG... --shard K/N --out OUT_DIR/shard_K_of_N.csv
# Exit status: 2 on a usage error (missing, non-numeric or out-of-range index, ...),
# else flexsense's. merge.sh joins the N files.
set -eu

me=shard.sh
die() {
    printf '%s: error: %s\n' "$me" "$*" >&2
    exit 2
}
usage() {
    sed -n '2,27s/^# \{0,1\}//p' "$0"
}

# uint NAME VALUE: VALUE as a decimal integer without leading zeros, in $REPLY.
uint() {
    case $2 in
        '' | *[!0-9]*) die "$1=\"$2\" is not a non-negative integer" ;;
    esac
    REPLY=$2
    while :; do
        case $REPLY in
            0?*) REPLY=${REPLY#0} ;;
            *) break ;;
        esac
    done
    [ "${#REPLY}" -le 9 ] || die "$1=$2 is too large"
}

shards=${SHARDS-}
out_dir=${OUT_DIR-}
while [ $# -gt 0 ]; do
    case $1 in
        --shards)
            [ $# -ge 2 ] || die "--shards needs a value"
            shards=$2
            shift 2
            ;;
        --shards=*)
            shards=${1#--shards=}
            shift
            ;;
        --out-dir)
            [ $# -ge 2 ] || die "--out-dir needs a value"
            out_dir=$2
            shift 2
            ;;
        --out-dir=*)
            out_dir=${1#--out-dir=}
            shift
            ;;
        -h | --help)
            usage
            exit 0
            ;;
        --)
            shift
            break
            ;;
        *) break ;;
    esac
done

scenario=${SCENARIO-}
if [ $# -gt 0 ]; then
    case $1 in
        -*) ;;
        *)
            scenario=$1
            shift
            ;;
    esac
fi
if [ $# -eq 0 ] && [ -n "${SWEEP_ARGS-}" ]; then
    set -f
    # shellcheck disable=SC2086 # splitting SWEEP_ARGS into words is the point
    set -- $SWEEP_ARGS
    set +f
fi
[ -n "$scenario" ] || die "no scenario: give it as the first argument or in SCENARIO"
for a in "$@"; do
    case $a in
        --shard | --shard=* | --out | --out=*)
            die "the sweep arguments must not contain $a: shard.sh sets --shard and --out"
            ;;
    esac
done

[ -n "$shards" ] || die "the number of shards is missing: set SHARDS or pass --shards N"
uint SHARDS "$shards"
n=$REPLY
[ "$n" -ge 1 ] || die "SHARDS=$shards: need at least 1 shard"
[ -n "$out_dir" ] || die "no output directory: set OUT_DIR or pass --out-dir DIR"

slurm=${SLURM_ARRAY_TASK_ID-}
kube=${JOB_COMPLETION_INDEX-}
if [ -n "$slurm" ] && [ -n "$kube" ]; then
    die "both SLURM_ARRAY_TASK_ID=$slurm and JOB_COMPLETION_INDEX=$kube are set: unset the one not from this scheduler"
elif [ -n "$slurm" ]; then
    uint SLURM_ARRAY_TASK_ID "$slurm"
    if [ "$REPLY" -lt 1 ] || [ "$REPLY" -gt "$n" ]; then
        die "SLURM_ARRAY_TASK_ID=$slurm is out of range 1..$n: submit the array 1-based, --array=1-$n (task K runs shard K/$n)"
    fi
    k=$REPLY
    from="SLURM_ARRAY_TASK_ID=$slurm"
elif [ -n "$kube" ]; then
    uint JOB_COMPLETION_INDEX "$kube"
    if [ "$REPLY" -gt $((n - 1)) ]; then
        die "JOB_COMPLETION_INDEX=$kube is out of range 0..$((n - 1)): the Job's completions must equal SHARDS=$n"
    fi
    k=$((REPLY + 1))
    from="JOB_COMPLETION_INDEX=$kube"
else
    die "no shard index: neither SLURM_ARRAY_TASK_ID (SLURM job array, --array=1-$n) nor JOB_COMPLETION_INDEX (Kubernetes Indexed Job) is set"
fi

flexsense=${FLEXSENSE:-flexsense}
command -v "$flexsense" >/dev/null 2>&1 ||
    die "FLEXSENSE=$flexsense: no such executable (set FLEXSENSE to the flexsense binary)"
if [ -z "${RAYON_NUM_THREADS-}" ] && [ -n "${SLURM_CPUS_PER_TASK-}" ]; then
    RAYON_NUM_THREADS=$SLURM_CPUS_PER_TASK
    export RAYON_NUM_THREADS
fi

mkdir -p "$out_dir"
out=$out_dir/shard_${k}_of_${n}.csv
printf '%s: %s: shard %s/%s -> %s\n' "$me" "$from" "$k" "$n" "$out" >&2
exec "$flexsense" sweep "$scenario" "$@" --shard "$k/$n" --out "$out"
