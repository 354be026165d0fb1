#!/usr/bin/env bash
# Real false loop closures: Latif's RRR Bicocca 25b graphs (odometry + BoW
# place-recognition loops at three acceptance thresholds, 0.000 with the most
# false positives) and New College, each solved by plain least squares, a
# Cauchy kernel on the loops, DCS, switchable constraints and GNC from the
# chordal guess. One row each: loops, loops rejected, final chi2 and, for
# Bicocca, the ATE against the GPS ground truth (Bicocca25b_GT_GPS via the
# per-pose timestamps; SE2-aligned, poses paired within 0.2 s) in metres and
# in % of the ground truth's extent. New College has no ground truth here
# (and nine edges from a vertex to itself, skipped).
#
# usage: tools/benchmark_rrr.sh [--bin build/tools/fullslam] [--data DIR]
set -euo pipefail
bin=build/tools/fullslam
data=${FULLSLAM_DATASETS:-$(cd "$(dirname "$0")/../.." && pwd)/shared/datasets}
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
rrr=$data/outliers/rrr_latif
if [[ ! -d $rrr ]]; then
  echo "RRR datasets not found at '$rrr' (set FULLSLAM_DATASETS or --data); nothing to do" >&2
  exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
json_field() { python3 -c "import json,sys; v=json.load(open(sys.argv[1])).get(sys.argv[2]); print('-' if v is None else (f'{v:.6g}' if isinstance(v,float) else v))" "$1" "$2"; }
# TUM from (t, x, y, yaw) columns.
to_tum() { awk '{printf "%s %s %s 0 0 0 %.17g %.17g\n", $1, $2, $3, sin($4/2), cos($4/2)}'; }
# The ground truth: CSV "t, x, y, yaw".
tr ',' ' ' < "$rrr/B25b/timestamps/Bicocca_2009-02-25b-GT-extended.csv" | to_tum > "$work/gt.tum"
extent=$(awk 'NR==1{ax=bx=$2; ay=by=$3} {if($2<ax)ax=$2; if($2>bx)bx=$2; if($3<ay)ay=$3; if($3>by)by=$3}
              END{print sqrt((bx-ax)^2+(by-ay)^2)}' "$work/gt.tum")
# Poses of an optimised graph with their timestamps (pose i at line i+1).
poses_tum() {
  awk 'NR==FNR {t[FNR-1]=$1; next} $1=="VERTEX_SE2" && ($2 in t) {print t[$2], $3, $4, $5}' \
    "$rrr/B25b/timestamps/B25b_timestamps.txt" "$1" | to_tum
}
printf '| graph | loops | method | rejected | final chi2 | ATE vs GPS [m] | [%% of extent] | s |\n'
printf '|---|---|---|---|---|---|---|---|\n'
for g in B25b/B25b_0.000.g2o B25b/B25b_0.500.g2o B25b/B25b_1.000.g2o NewCollege/NewCollege_odometry_bow_tr.g2o; do
  name=$(basename "$g" .g2o)
  for method in none cauchy dcs switchable gnc; do
    flags=(--outliers "$method" --init chordal)
    [[ $method == cauchy ]] && flags=(--robust cauchy:1 --robust-on loops --init chordal)
    flags+=(--skip-self-edges)  # NewCollege has nine edges from a vertex to itself.
    start=$(date +%s.%N)
    if ! "$bin" optimize "$rrr/$g" -o "$work/o.g2o" --quiet "${flags[@]}" \
         --json "$work/o.json" > /dev/null 2> "$work/err"; then
      printf '| %s | | %s | failed: %s | | | | |\n' "$name" "$method" "$(head -c 80 "$work/err")"
      continue
    fi
    end=$(date +%s.%N)
    ate=- pct=-
    if [[ $g == B25b/* ]]; then
      poses_tum "$work/o.g2o" > "$work/o.tum"
      if "$bin" eval "$work/o.tum" "$work/gt.tum" --max-dt 0.2 --json "$work/e.json" > /dev/null; then
        ate=$(json_field "$work/e.json" ate_rmse)
        pct=$(python3 -c "print(f'{100*float(\"$ate\")/float(\"$extent\"):.3g}')")
      fi
    fi
    printf '| %s | %s | %s | %s | %s | %s | %s | %.2f |\n' "$name" \
      "$(json_field "$work/o.json" loop_closures)" "$method" "$(json_field "$work/o.json" outliers)" \
      "$(json_field "$work/o.json" final_chi2)" "$ate" "$pct" "$(echo "$end - $start" | bc)"
  done
done
