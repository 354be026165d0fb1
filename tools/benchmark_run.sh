#!/usr/bin/env bash
# Online full SLAM against the EKF on the filter's decisions (`fullslam run`,
# solve every 100 poses, --no-back-end-association):
# one row per log and association — ATE of the graph, the EKF and dead
# reckoning (against the truth, or GPS for Victoria Park; the landmark map
# error for UTIAS, whose shared copy has no robot truth), the landmark
# counts, the support test's dropped pairings and the real-time factor.
# Logs: data/sim_*.log, a 5000-step Victoria-like simulation, and the real
# Victoria Park and UTIAS MR.CLAM 1 (robots 1 and 2) logs where ../shared/datasets has them.
# Then the association tables against the true ids — the simulated logs,
# and UTIAS against its barcode ids (`run --association jcbb` on the default
# schedule: the default (every back-end pass), none of them
# (--no-back-end-association) and a chosen few): landmarks, precision /
# recall, the map error over every landmark (and the ATE where there is a
# truth), the graph's beside the EKF's.
#
# usage: tools/benchmark_run.sh [--bin build/tools/fullslam] [--data DIR] [-- EXTRA RUN FLAGS]
set -euo pipefail
bin=build/tools/fullslam
data=${FULLSLAM_DATASETS:-$(cd "$(dirname "$0")/../.." && pwd)/shared/datasets}
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# The first table is on the filter's decisions unless the extra flags name
# back-end passes.
own=(--no-back-end-association)
for flag in ${extra[@]+"${extra[@]}"}; do
  case $flag in --merge-landmarks|--reassociate|--reassociate-islands|--split-landmarks) own=() ;; esac
done
row() {  # row NAME LOG ASSOCIATION METRIC(ate|map)
  if ! "$bin" run "$2" -o "$work/out" --quiet --association "$3" --solve-every 100 \
    ${own[@]+"${own[@]}"} ${extra[@]+"${extra[@]}"} > /dev/null 2> "$work/err"; then
    printf '| %s | %s | failed: %s |\n' "$1" "$3" "$(tail -1 "$work/err")"; return
  fi
  python3 - "$work/out/summary.json" "$1" "$3" "$4" <<'PY'
import json, sys
j = json.load(open(sys.argv[1])); name, assoc, metric = sys.argv[2:5]
e, g = j["ekf"], j["graph"]
def f(v): return "–" if v is None else f"{v:.4g}"
if metric == "map":
    ge, ee, oe = g["map_error"]["rmse"], e["map_error"]["rmse"], None
else:
    ge, ee, oe = g["ate_rmse"], e["ate_rmse"], j["odometry"]["ate_rmse"]
print(f"| {name} | {assoc} | {f(ge)} | {f(ee)} | {f(oe)} | {g['landmarks']} | "
      f"{e.get('unsupported_pairings_dropped', 0)} | {j['realtime_factor']:.0f}× |")
PY
}
printf '| log | association | graph | EKF | odometry | landmarks | unsupported dropped | × real time |\n|---|---|---|---|---|---|---|---|\n'
for log in data/sim_uniform.log data/sim_manhattan.log data/sim_victoria.log data/sim_ambiguous.log; do
  for a in known jcbb; do row "$log" "$log" "$a" ate; done
done
"$bin" simulate --world victoria --steps 5000 --seed 7 -o "$work/vic5000.log" > /dev/null
for a in known jcbb; do row "vic5000 (simulate --world victoria --steps 5000 --seed 7)" "$work/vic5000.log" "$a" ate; done
if [[ -d $data/landmark2d/victoria_park ]]; then
  "$bin" import victoria-park "$data/landmark2d/victoria_park" -o "$work/vp.log" --quiet > /dev/null
  row "Victoria Park (vs GPS)" "$work/vp.log" jcbb ate
else
  echo "Victoria Park: datasets not found at '$data' (set FULLSLAM_DATASETS or --data); skipped" >&2
fi
if [[ -d $data/range_bearing/mrclam/MRCLAM_Dataset1 ]]; then
  for robot in 1 2; do
    "$bin" import utias "$data/range_bearing/mrclam/MRCLAM_Dataset1" --robot $robot -o "$work/utias$robot.log" --quiet > /dev/null
    for a in known jcbb; do row "UTIAS MR.CLAM 1 robot $robot (map error)" "$work/utias$robot.log" "$a" map; done
  done
fi
assoc_row() {  # assoc_row NAME LOG FLAGS...
  local name=$1 log=$2; shift 2
  if ! "$bin" run "$log" -o "$work/assoc" --quiet --association jcbb "$@" > /dev/null 2> "$work/err"; then
    printf '| %s | %s | failed: %s |\n' "$name" "$*" "$(tail -1 "$work/err")"; return
  fi
  python3 - "$work/assoc/summary.json" "$name" "${*:-(default)}" <<'PY'
import json, sys
j = json.load(open(sys.argv[1])); name, flags = sys.argv[2:4]
def f(block):
    ate = block.get('ate_rmse')
    return (f"{block['landmarks']}, {block['precision']:.4f} / {block['recall']:.3f}, "
            f"{block['map_error_all']['rmse']:.3f} m" + (f", ATE {ate:.3f} m" if ate else ""))
print(f"| {name} | {flags} | {f(j['graph'])} | {f(j['ekf'])} |")
PY
}
printf '\n| simulated | flags | graph: landmarks, precision / recall, map error over every landmark, ATE | EKF: the same |\n|---|---|---|---|\n'
# A harder ambiguous world than data/sim_ambiguous.log: 40 twin pairs 0.5 m
# apart and one false detection per scan, three seeds.
for seed in 1 2 3; do
  "$bin" simulate --world uniform --steps 2000 --seed $seed --ambiguous-pairs 40 --clutter 1 \
    -o "$work/ambiguous40_seed$seed.log" > /dev/null
done
for log in "$work/vic5000.log" data/sim_victoria.log data/sim_ambiguous.log "$work"/ambiguous40_seed*.log; do
  assoc_row "$(basename "$log" .log)" "$log" --no-back-end-association
  assoc_row "$(basename "$log" .log)" "$log"
done
if [[ -d $data/range_bearing/mrclam/MRCLAM_Dataset1 ]]; then
  printf '\n| UTIAS MR.CLAM 1 | flags | graph: landmarks, precision / recall, map error over every landmark | EKF: the same |\n|---|---|---|---|\n'
  for robot in 1 2; do
    assoc_row "robot $robot" "$work/utias$robot.log" --no-back-end-association
    assoc_row "robot $robot" "$work/utias$robot.log" --merge-landmarks --reassociate --reassociate-islands
    assoc_row "robot $robot" "$work/utias$robot.log"
  done
else
  echo "UTIAS: datasets not found at '$data' (set FULLSLAM_DATASETS or --data); skipped" >&2
fi
