#!/bin/sh
# Merge the N shards that shard.sh wrote into the CSV of the unsharded sweep.
#
#   merge.sh [--shards N] [--out FILE.csv] [OUT_DIR]
#
# Settings (an argument wins over its variable):
#   SHARDS     --shards N   the number of shards N
#   OUT_DIR    OUT_DIR      the directory holding shard_1_of_N.csv .. shard_N_of_N.csv
#   MERGED     --out FILE   the merged CSV (default: OUT_DIR/merged.csv)
#   FLEXSENSE  the flexsense binary (default: flexsense on PATH)
#
# Exactly the N files shard_K_of_N.csv, K = 1..N, must be in OUT_DIR: a missing one
# (a task failed or has not finished) or one with K outside 1..N is an error naming
# them. Then it runs (stdout is the sweep's summary)
#   $FLEXSENSE sweep merge OUT_DIR/shard_1_of_N.csv ... OUT_DIR/shard_N_of_N.csv --out FILE
# which checks that every run is there exactly once, from the same sweep.
# Exit status: 2 on a usage error or a missing shard, else flexsense's.
set -eu

me=merge.sh
die() {
    printf '%s: error: %s\n' "$me" "$*" >&2
    exit 2
}
usage() {
    sed -n '2,18s/^# \{0,1\}//p' "$0"
}

shards=${SHARDS-}
out_dir=${OUT_DIR-}
merged=${MERGED-}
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
        --out)
            [ $# -ge 2 ] || die "--out needs a value"
            merged=$2
            shift 2
            ;;
        --out=*)
            merged=${1#--out=}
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
        -*) die "unknown option $1 (see --help)" ;;
        *) break ;;
    esac
done
if [ $# -gt 0 ]; then
    out_dir=$1
    shift
fi
[ $# -eq 0 ] || die "unexpected arguments: $*"

[ -n "$shards" ] || die "the number of shards is missing: set SHARDS or pass --shards N"
case $shards in
    '' | *[!0-9]* | 0*) die "SHARDS=\"$shards\" is not a positive integer" ;;
esac
[ "${#shards}" -le 9 ] || die "SHARDS=$shards is too large"
n=$shards
[ -n "$out_dir" ] || die "no shard directory: set OUT_DIR or give it as the argument"
[ -d "$out_dir" ] || die "OUT_DIR=$out_dir is not a directory"
[ -n "$merged" ] || merged=$out_dir/merged.csv

# Files named like a shard of N whose K is not 1..N: not from shard.sh with SHARDS=N.
stray=""
for f in "$out_dir"/shard_*_of_"$n".csv; do
    [ -e "$f" ] || continue
    k=${f##*/}
    k=${k#shard_}
    k=${k%_of_"$n".csv}
    case $k in
        '' | *[!0-9]* | 0*) stray="$stray ${f##*/}" ;;
        *) if [ "${#k}" -gt 9 ] || [ "$k" -gt "$n" ]; then stray="$stray ${f##*/}"; fi ;;
    esac
done
[ -z "$stray" ] || die "$out_dir holds files that are no shard K of 1..$n:$stray"

missing=""
count=0
set --
k=1
while [ "$k" -le "$n" ]; do
    f=$out_dir/shard_${k}_of_${n}.csv
    if [ -f "$f" ]; then
        set -- "$@" "$f"
    else
        count=$((count + 1))
        # Name the first 20; a count says the rest.
        [ "$count" -gt 20 ] || missing="$missing shard_${k}_of_${n}.csv"
    fi
    k=$((k + 1))
done
if [ "$count" -gt 0 ]; then
    [ "$count" -le 20 ] || missing="$missing ... ($((count - 20)) more)"
    other=""
    for f in "$out_dir"/shard_*_of_*.csv; do
        [ -e "$f" ] || continue
        case ${f##*/} in
            shard_*_of_"$n".csv) ;;
            *) other="$other ${f##*/}" ;;
        esac
    done
    [ -z "$other" ] || other=" (the directory also holds shards of another count:$other; is SHARDS=$n right?)"
    die "$count of $n shards missing in $out_dir:$missing (a task failed or has not finished)$other"
fi

flexsense=${FLEXSENSE:-flexsense}
command -v "$flexsense" >/dev/null 2>&1 ||
    die "FLEXSENSE=$flexsense: no such executable (set FLEXSENSE to the flexsense binary)"
printf '%s: merging %s shards of %s -> %s\n' "$me" "$n" "$out_dir" "$merged" >&2
exec "$flexsense" sweep merge "$@" --out "$merged"
