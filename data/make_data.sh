#!/usr/bin/env bash
# Regenerates every file in data/ with the fullslam simulator (seeded: the
# same command gives the same bytes). ctest checks that the committed files
# are exactly what this script writes.
#   data/make_data.sh FULLSLAM_BINARY [OUTPUT_DIR=data]
set -euo pipefail
bin=$1
out=${2:-$(dirname "$0")}
"$bin" simulate --world uniform --steps 500 --seed 1 \
  -o "$out/sim_uniform.log" --g2o "$out/sim_uniform.g2o" > /dev/null
"$bin" simulate --world manhattan --steps 1000 --seed 2 --fov 3.14159 --max-range 12 \
  -o "$out/sim_manhattan.log" --g2o "$out/sim_manhattan.g2o" > /dev/null
"$bin" simulate --world victoria --steps 1000 --seed 3 --speed 2 --detection-probability 0.9 \
  --clutter 0.2 -o "$out/sim_victoria.log" --g2o "$out/sim_victoria.g2o" > /dev/null
"$bin" simulate --world uniform --steps 500 --seed 4 --ambiguous-pairs 10 --clutter 0.5 \
  -o "$out/sim_ambiguous.log" > /dev/null
