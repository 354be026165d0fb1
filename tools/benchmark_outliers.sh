#!/usr/bin/env bash
# False loop closures: for each pose graph, copies with 10, 100 and 1000
# random false loops (`fullslam corrupt`, seed 1), each solved by plain least
# squares, a Cauchy kernel on the loops, DCS, switchable constraints and
# GNC; one row each: precision and recall of the rejected loops against the
# added ones, and the ATE to the outlier-free optimum as a percentage of
# the trajectory's extent (bounding-box diagonal; the target is < 1%); every
# solve starts from --init chordal.
#
# usage: tools/benchmark_outliers.sh [--bin build/tools/fullslam] [--data DIR]
#                                   [--counts "10 100 1000"] [--graphs "pose2d/se-sync/intel.g2o ..."]
#                                   [--methods "none cauchy dcs switchable gnc"]
set -euo pipefail
bin=build/tools/fullslam
data=${FULLSLAM_DATASETS:-$(cd "$(dirname "$0")/../.." && pwd)/shared/datasets}
counts="10 100 1000"
methods="none cauchy dcs switchable gnc"
graphs="pose2d/se-sync/intel.g2o pose2d/carlone_via_cpl-slam/M3500.g2o pose3d/se-sync/sphere2500.g2o"
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --counts) counts=$2; shift 2 ;;
    --graphs) graphs=$2; shift 2 ;;
    --methods) methods=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [[ ! -d $data ]]; then
  echo "datasets not found at '$data' (set FULLSLAM_DATASETS or --data); nothing to do" >&2
  exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
json_field() { python3 -c "import json,sys; v=json.load(open(sys.argv[1])).get(sys.argv[2]); print('-' if v is None else (f'{v:.4g}' if isinstance(v,float) else v))" "$1" "$2"; }
extent() {  # Bounding-box diagonal of the poses of a g2o file.
  awk '$1 ~ /^VERTEX_SE2|^VERTEX_SE3/ {x=$3; y=$4; z=($1 ~ /SE3/)?$5:0;
       if (n++ == 0) {ax=bx=x; ay=by=y; az=bz=z}
       if (x<ax) ax=x; if (x>bx) bx=x; if (y<ay) ay=y; if (y>by) by=y; if (z<az) az=z; if (z>bz) bz=z}
       END {print sqrt((bx-ax)^2 + (by-ay)^2 + (bz-az)^2)}' "$1"
}
printf '| graph | false loops | method | rejected | precision | recall | ATE to optimum [%% of extent] | s |\n|---|---|---|---|---|---|---|---|\n'
for g in $graphs; do
  name=$(basename "$g" .g2o)
  "$bin" optimize "$data/$g" -o "$work/ref.g2o" --quiet --init chordal > /dev/null
  ext=$(extent "$work/ref.g2o")
  for n in $counts; do
    "$bin" corrupt "$data/$g" -o "$work/c.g2o" --false-loops "$n" --seed 1 --labels "$work/c.labels" > /dev/null
    for method in $methods; do
      # From the chordal guess (whose linear problems are themselves solved
      # with GNC over the loops when an outlier method is on).
      flags=(--outliers "$method" --init chordal)
      [[ $method == cauchy ]] && flags=(--robust cauchy:1 --robust-on loops --init chordal)
      start=$(date +%s.%N)
      if ! "$bin" optimize "$work/c.g2o" -o "$work/o.g2o" --quiet "${flags[@]}" \
           --true-outliers "$work/c.labels" --json "$work/o.json" > /dev/null 2>&1; then
        printf '| %s | %s | %s | failed | | | | |\n' "$name" "$n" "$method"; continue
      fi
      end=$(date +%s.%N)
      ate=$("$bin" eval "$work/o.g2o" "$work/ref.g2o" --json "$work/e.json" > /dev/null && json_field "$work/e.json" ate_rmse)
      pct=$(python3 -c "print(f'{100*float(\"$ate\")/float(\"$ext\"):.3g}')")
      printf '| %s | %s | %s | %s | %s | %s | %s | %.2f |\n' "$name" "$n" "$method" \
        "$(json_field "$work/o.json" outliers)" "$(json_field "$work/o.json" outlier_precision)" \
        "$(json_field "$work/o.json" outlier_recall)" "$pct" "$(echo "$end - $start" | bc)"
    done
  done
done
