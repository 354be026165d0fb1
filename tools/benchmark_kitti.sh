#!/usr/bin/env bash
# Real false loop closures: Latif's KITTI 05 and 06 graphs (libviso2
# odometry + DLoopDetector loops at three acceptance thresholds α; 0.00
# accepts the most false ones), each solved by plain least squares, a
# Cauchy kernel on the loops, DCS, switchable constraints and GNC from the
# chordal guess. The false loops are those not listed in the α's
# `_GT_LC.txt`; the reference is the optimum of odometry + the true loops
# (`kitti_NN_odom_GT_LC.g2o`). One row each: loops, false ones, rejected,
# precision and recall of the rejection, and the ATE to the reference in
# metres and in % of its extent.
#
# usage: tools/benchmark_kitti.sh [--bin build/tools/fullslam] [--data DIR] [--methods "..."]
set -euo pipefail
bin=build/tools/fullslam
data=${FULLSLAM_DATASETS:-$(cd "$(dirname "$0")/../.." && pwd)/shared/datasets}
methods="none cauchy dcs switchable gnc"
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --methods) methods=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
kitti=$data/outliers/kitti_latif
if [[ ! -d $kitti ]]; then
  echo "KITTI outlier sets not found at '$kitti' (set FULLSLAM_DATASETS or --data); nothing to do" >&2
  exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
json_field() { python3 -c "import json,sys; v=json.load(open(sys.argv[1])).get(sys.argv[2]); print('-' if v is None else (f'{v:.4g}' if isinstance(v,float) else v))" "$1" "$2"; }
extent() {  # Bounding-box diagonal of the poses of a g2o file.
  awk '$1 == "VERTEX_SE2" {if (n++ == 0) {ax=bx=$3; ay=by=$4}
       if ($3<ax) ax=$3; if ($3>bx) bx=$3; if ($4<ay) ay=$4; if ($4>by) by=$4}
       END {print sqrt((bx-ax)^2 + (by-ay)^2)}' "$1"
}
printf '| sequence | α | loops | false | method | rejected | precision | recall | ATE to reference [m] | [%% of extent] | s |\n'
printf '|---|---|---|---|---|---|---|---|---|---|---|\n'
for seq in 05 06; do
  dir=$kitti/$seq
  [[ -d $dir ]] || continue
  "$bin" optimize "$dir/kitti_${seq}_odom_GT_LC.g2o" -o "$work/ref.g2o" --quiet --init chordal > /dev/null
  ext=$(extent "$work/ref.g2o")
  for alpha in 0.00 0.50 1.00; do
    g=$dir/kitti_${seq}_alpha_$alpha.g2o
    [[ -f $g ]] || continue
    # Loops: EDGE_SE2 between non-consecutive poses; false: not in the list.
    awk 'NR==FNR {if (NF >= 2) {t[$1 " " $2]=1; t[$2 " " $1]=1}; next}
         $1 == "EDGE_SE2" && ($3 - $2 > 1 || $2 - $3 > 1) {n++; if (!(($2 " " $3) in t)) print $2, $3}
         END {print n > "/dev/stderr"}' "$dir/kitti_${seq}_alpha_${alpha}_GT_LC.txt" "$g" \
      > "$work/false.txt" 2> "$work/loops.txt"
    loops=$(cat "$work/loops.txt")
    nfalse=$(wc -l < "$work/false.txt")
    for method in $methods; do
      flags=(--outliers "$method" --init chordal)
      [[ $method == cauchy ]] && flags=(--robust cauchy:1 --robust-on loops --init chordal)
      start=$(date +%s.%N)
      if ! "$bin" optimize "$g" -o "$work/o.g2o" --quiet "${flags[@]}" \
           --true-outliers "$work/false.txt" --json "$work/o.json" > /dev/null 2> "$work/err"; then
        printf '| %s | %s | %s | %s | %s | failed: %s | | | | | |\n' "$seq" "$alpha" "$loops" "$nfalse" \
          "$method" "$(head -c 80 "$work/err")"
        continue
      fi
      end=$(date +%s.%N)
      "$bin" eval "$work/o.g2o" "$work/ref.g2o" --json "$work/e.json" > /dev/null
      ate=$(json_field "$work/e.json" ate_rmse)
      pct=$(python3 -c "print(f'{100*float(\"$ate\")/float(\"$ext\"):.3g}')")
      printf '| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %.2f |\n' "$seq" "$alpha" "$loops" \
        "$nfalse" "$method" "$(json_field "$work/o.json" outliers)" \
        "$(json_field "$work/o.json" outlier_precision)" "$(json_field "$work/o.json" outlier_recall)" \
        "$ate" "$pct" "$(echo "$end - $start" | bc)"
    done
  done
done
