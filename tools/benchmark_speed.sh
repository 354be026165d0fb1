#!/usr/bin/env bash
# The speed table: incremental solving against the batch solve (INTEL,
# city10000), the online run on Victoria Park (a solve every 100 poses on one
# thread, the default schedule on one thread and on two),
# the EKF update against the memory floor, and the offline datasets —
# whole-process wall time and peak memory of `fullslam optimize`, side by
# side with g2o when G2O_BIN names its command-line tool (built outside the
# repository: docs/optimize.md, "Against g2o").
#
# usage: tools/benchmark_speed.sh [--build DIR] [--data DIR] [--runs N]
#                                 [--only incremental|run|ekf|offline]...
#   G2O_BIN=/path/to/g2o  G2O_SOLVER=gn_var_cholmod (default)
set -euo pipefail
cd "$(dirname "$0")/.."
build=build
data=${FULLSLAM_DATASETS:-$(cd .. && pwd)/shared/datasets}
runs=5
only=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --build) build=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --runs) runs=$2; shift 2 ;;
    --only) only+=("$2"); shift 2 ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
wanted() { [[ ${#only[@]} -eq 0 ]] || [[ " ${only[*]} " == *" $1 "* ]]; }
if [[ ! -d $data ]]; then
  echo "datasets not found at '$data' (set FULLSLAM_DATASETS or --data); nothing to do" >&2
  exit 0
fi
fullslam=$build/tools/fullslam
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# median of the numbers on stdin
median() { sort -g | awk '{v[NR] = $1} END {print v[int((NR + 1) / 2)]}'; }
# "$@" run $runs times: median whole-process wall seconds and peak MiB
# ("failed failed" when it exits non-zero)
# (wall to the millisecond: time(1)'s %e has 10 ms steps, a fifth of the
# small datasets' runs)
measure() {
  local walls=() mems=() m start end
  for ((r = 0; r < runs; ++r)); do
    start=$(date +%s%N)
    if ! /usr/bin/time -f '%M' -o "$tmp/time" "$@" > "$tmp/out" 2>&1; then
      echo failed failed
      return
    fi
    end=$(date +%s%N)
    read -r m < "$tmp/time"
    walls+=("$(awk -v a="$start" -v b="$end" 'BEGIN {printf "%.3f", (b - a) / 1e9}')") mems+=("$m")
  done
  echo "$(printf '%s\n' "${walls[@]}" | median)" \
    "$(printf '%s\n' "${mems[@]}" | median | awk '{printf "%.1f", $1 / 1024}')"
}
# the chi2 of a graph file's values (fullslam's evaluation of any solver's output)
chi2_of() {
  "$fullslam" optimize "$1" --init file --max-iterations 1 -o "$tmp/check.g2o" 2>&1 |
    sed -n 's/^converged: chi2 \([^ ]*\) .*/\1/p; s/^no convergence: chi2 \([^ ]*\) .*/\1/p' | head -1
}

if wanted incremental; then
  echo "== incremental solving: an update after every pose, the newest pose read, a full solve at the end"
  "$build/benchmarks/fullslam_replay_benchmark" --repeat "$runs" \
    "$data/pose2d/se-sync/intel.g2o" "$data/pose2d/se-sync/city10000.g2o" || echo "  failed"
fi

if wanted run; then
  echo "== Victoria Park, run --association jcbb ($runs run(s) of each schedule)"
  if "$fullslam" import victoria-park "$data/landmark2d/victoria_park" -o "$tmp/vp.log" > /dev/null; then
    for mode in "periodic, one thread" "default, one thread" default; do
      flags=()
      [[ $mode == periodic* ]] && flags=(--solve-every 100)
      [[ $mode == *"one thread" ]] && flags+=(--one-thread)
      for ((r = 0; r < runs; ++r)); do
        if "$fullslam" run "$tmp/vp.log" -o "$tmp/vp_run" --association jcbb --quiet "${flags[@]}" \
          > "$tmp/run.txt" 2>&1; then
          sed -n "1s/^/  $mode: /p" "$tmp/run.txt"
        else
          echo "  $mode: failed ($(tail -1 "$tmp/run.txt"))"
        fi
        rm -rf "$tmp/vp_run"
      done
    done
  else
    echo "  import of Victoria Park failed"
  fi
fi

if wanted ekf; then
  echo "== EKF update against the streaming floor (median of $runs)"
  { "$build/benchmarks/fullslam_benchmarks" --benchmark_filter='BM_(EkfUpdate|StreamingFloor)/(800|1600)$' \
    --benchmark_repetitions="$runs" --benchmark_report_aggregates_only=true --benchmark_format=csv \
    2> /dev/null || echo "failed"; } | awk -F, '/_median/ {gsub(/"/, "", $1); split($1, a, "/"); sub(/_median/, "", a[2]);
      t[a[1] "/" a[2]] = $3; n[a[2]] = 1}
      END {for (k in n) printf "  %s landmarks: update %.0f us, floor %.0f us, ratio %.2f\n", k,
           t["BM_EkfUpdate/" k], t["BM_StreamingFloor/" k], t["BM_EkfUpdate/" k] / t["BM_StreamingFloor/" k]}'
fi

if wanted offline; then
  echo "== offline: fullslam optimize (defaults) whole process, median of $runs${G2O_BIN:+; g2o ${G2O_SOLVER:-gn_var_cholmod} -i -100 (until its gain is below 1e-6)}"
  printf '  %-40s %9s %9s %14s' file wall_s MiB chi2
  [[ -n ${G2O_BIN:-} ]] && printf ' %9s %9s %14s %7s' g2o_s g2o_MiB g2o_chi2 ratio
  echo
  for f in pose3d/se-sync/parking-garage.g2o landmark2d/victoria_park/victoriaPark.g2o \
           pose2d/se-sync/MIT.g2o pose3d/se-sync/sphere2500.g2o pose2d/carlone_via_cpl-slam/FR079.g2o \
           pose2d/se-sync/intel.g2o pose2d/carlone_via_cpl-slam/M3500.g2o pose2d/se-sync/city10000.g2o \
           pose2d/risam/csail.g2o pose3d/se-sync/torus3D.g2o landmark2d/cityTrees10000/cityTrees10000.g2o; do
    [[ -f $data/$f ]] || continue
    rm -f "$tmp/ours.g2o"
    read -r ours ours_mib < <(measure "$fullslam" optimize "$data/$f" -o "$tmp/ours.g2o" --quiet)
    if [[ $ours == failed ]]; then
      echo "  $f: fullslam failed"
      continue
    fi
    printf '  %-40s %9s %9s %14s' "$f" "$ours" "$ours_mib" "$(chi2_of "$tmp/ours.g2o")"
    if [[ -n ${G2O_BIN:-} ]]; then
      rm -f "$tmp/g2o.g2o"
      read -r theirs theirs_mib < <(measure "$G2O_BIN" -solver "${G2O_SOLVER:-gn_var_cholmod}" -i -100 \
        -o "$tmp/g2o.g2o" "$data/$f")
      # g2o exits 0 on a file it cannot read (LANDMARK2 lines): no output then.
      [[ $theirs == failed || -s $tmp/g2o.g2o ]] || theirs=unread
      if [[ $theirs == unread || $theirs == failed ]]; then
        printf ' %9s' "g2o: $theirs"
      else
        printf ' %9s %9s %14s %7s' "$theirs" "$theirs_mib" "$(chi2_of "$tmp/g2o.g2o")" \
          "$(awk -v a="$ours" -v b="$theirs" 'BEGIN {printf "%.2f", (b > 0 ? a / b : 0)}')"
      fi
    fi
    echo
  done
fi
