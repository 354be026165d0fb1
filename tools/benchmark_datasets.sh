#!/usr/bin/env bash
# Optimises every graph file of the shared datasets with `fullslam optimize`
# (default options unless given after --) and prints one table row each:
# file, V/E, initial chi2, final chi2, REFERENCE.md's best, iterations,
# whole-process wall time (median of --runs runs).
#
# usage: tools/benchmark_datasets.sh [--bin build/tools/fullslam] [--data DIR]
#                                   [--runs N] [--filter REGEX] [-- extra optimize flags]
set -euo pipefail
bin=build/tools/fullslam
data=${FULLSLAM_DATASETS:-$(cd "$(dirname "$0")/../.." && pwd)/shared/datasets}
runs=3
filter=.
extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --bin) bin=$2; shift 2 ;;
    --data) data=$2; shift 2 ;;
    --runs) runs=$2; shift 2 ;;
    --filter) filter=$2; shift 2 ;;
    --) shift; extra=("$@"); break ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [[ ! -d $data ]]; then
  echo "datasets not found at '$data' (set FULLSLAM_DATASETS or --data); nothing to do" >&2
  exit 0
fi
# Best known chi2 from REFERENCE.md, by file.
declare -A best=(
  [pose2d/carlone_via_cpl-slam/M3500.g2o]=137.912951
  [pose2d/se-sync/intel.g2o]=45.004696
  [pose2d/se-sync/MIT.g2o]=41.163269
  [pose2d/risam/csail.g2o]=38.956286
  [pose2d/carlone_via_cpl-slam/FR079.g2o]=37.598468
  [pose2d/se-sync/city10000.g2o]=511.985164
  [landmark2d/victoria_park/victoriaPark.g2o]=30607.1901
  [landmark2d/cityTrees10000/cityTrees10000.g2o]=570.154837
  [pose3d/se-sync/sphere2500.g2o]=727.149253
  [pose3d/se-sync/torus3D.g2o]=14574.7465
  [pose3d/se-sync/parking-garage.g2o]=1.238684
  [pose2d/se-sync/CSAIL.g2o]=40.555129
  [pose2d/se-sync/manhattan.g2o]=3549.03683
  [pose2d/se-sync/kitti_02.g2o]=78.764327
  [pose2d/se-sync/kitti_05.g2o]=157.104365
  [pose2d/vertigo/intel.g2o]=546.461112
  [pose2d/vertigo/manhattan_Olson/manhattanOlson3500.g2o]=146.076745
  [pose2d/vertigo/manhattan_g2o/manhattanOlson3500.g2o]=146.076613
  [pose2d/vertigo/ring/ring.g2o]=11.163101
  [pose2d/vertigo/ring/ring_groundTruth.g2o]=0
  [pose2d/vertigo/ringCity/ringCity.g2o]=262.817533
  [pose2d/vertigo/ringCity/ringCity_groundTruth.g2o]=0
  [pose3d/gtsam/Klaus3.g2o]=0.009118
  [pose3d/gtsam/toyExample.g2o]=0
  [pose3d/se-sync/smallGrid3D.g2o]=458.153795
  [pose3d/se-sync/tinyGrid3D.g2o]=6.727882
)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
printf '%-52s %13s %14s %14s %14s %8s %5s %8s %s\n' file "V/E" initial_chi2 final_chi2 reference "ratio" iters wall_s termination
status=0
while IFS= read -r path; do
  rel=${path#"$data"/}
  [[ $rel =~ $filter ]] || continue
  # Not graphs: raw logs, format notes, node tables.
  case $rel in *groundTruth.dat|*GT_LC.txt|*/acfr_ascii/*|*/rfs-slam_processed/*|*/info.txt) continue ;; esac
  times=()
  for ((r = 0; r < runs; r++)); do
    t0=$(date +%s.%N)
    if ! "$bin" optimize "$path" -o "$tmp/out.g2o" --json "$tmp/s.json" --quiet "${extra[@]}" \
        > "$tmp/log" 2>&1; then
      printf '%-52s FAILED: %s\n' "$rel" "$(tail -1 "$tmp/log")"
      status=1
      continue 2
    fi
    t1=$(date +%s.%N)
    times+=("$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.4f", b - a }')")
  done
  wall=$(printf '%s\n' "${times[@]}" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
  field() { sed -n "s/^  \"$1\": \"\{0,1\}\([^\",]*\)\"\{0,1\},\{0,1\}$/\1/p" "$tmp/s.json" | head -1; }
  np=$(field num_poses); nl=$(field num_landmarks); e=$(field num_edges)
  i=$(field initial_chi2); f=$(field final_chi2); it=$(field iterations)
  term=$(field termination | tr ' ' _)
  v=$((np + nl))
  ref=${best[$rel]:-}
  ratio=-
  if [[ -n $ref ]]; then
    ratio=$(awk -v f="$f" -v r="$ref" 'BEGIN { if (r > 0) printf "%.6f", f / r; else if (f < 1e-6) print "ok"; else printf "%.3g", f }')
  fi
  printf '%-52s %13s %14.6g %14.9g %14s %8s %5s %8.3f %s\n' "$rel" "$v/$e" "$i" "$f" "${ref:--}" "$ratio" "$it" "$wall" "$term"
done < <(find "$data/pose2d" "$data/pose3d" "$data/landmark2d" -type f \( -name '*.g2o' -o -name '*.txt' -o -name '*.graph' -o -name '*.toro' \) | sort)
exit $status
