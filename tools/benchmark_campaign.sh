#!/usr/bin/env bash
# A campaign's wall time with 1 and 2 local worker processes (`--jobs`),
# with --slurm too where a cluster is up (tools/start_slurm.sh), and whether
# every executor gave the same campaign.json. One table row per executor.
#
# usage: tools/benchmark_campaign.sh [--bin build/tools/fullslam] [--runs N] [--steps S]
set -euo pipefail
bin=build/tools/fullslam
runs=40
steps=200
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --runs) runs=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
bin=$(realpath "$bin")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cat > "$work/spec.json" << EOF2
{"worlds": ["uniform"], "steps": $steps, "estimators": ["ekf", "ukf", "graph"], "runs": $runs, "seed": 1}
EOF2
seconds() { local t0; t0=$(date +%s.%N); "$@" > /dev/null; echo "$(date +%s.%N) - $t0" | bc; }
t1=$(seconds "$bin" campaign "$work/spec.json" -o "$work/j1" --jobs 1 -q)
t2=$(seconds "$bin" campaign "$work/spec.json" -o "$work/j2" --jobs 2 -q)
echo "campaign: $runs shards of $steps steps (ekf, ukf, graph), $(nproc) CPUs"
echo "| executor | wall time [s] | speed-up | campaign.json |"
echo "|---|---|---|---|"
printf '| --jobs 1 | %.2f | 1.00 | reference |\n' "$t1"
same() { cmp -s "$work/j1/campaign.json" "$1/campaign.json" && echo "identical" || echo "DIFFERS"; }
printf '| --jobs 2 | %.2f | %.2f | %s |\n' "$t2" "$(echo "$t1 / $t2" | bc -l)" "$(same "$work/j2")"
if command -v sbatch > /dev/null && sinfo -h -o %T 2> /dev/null | grep -Eq 'idle|mixed'; then
  ts=$(seconds "$bin" campaign "$work/spec.json" -o "$work/slurm" --slurm --wait -q)
  printf '| --slurm (one node, %s CPUs) | %.2f | %.2f | %s |\n' "$(nproc)" "$ts" \
    "$(echo "$t1 / $ts" | bc -l)" "$(same "$work/slurm")"
  tp=$(seconds "$bin" campaign "$work/spec.json" -o "$work/packed" --slurm --wait --shards-per-task 10 -q)
  printf '| --slurm --shards-per-task 10 | %.2f | %.2f | %s |\n' "$tp" \
    "$(echo "$t1 / $tp" | bc -l)" "$(same "$work/packed")"
fi
