#!/usr/bin/env bash
# Quick start, step 1: install what is missing, build, run the main job.
#
#   tools/quickstart.sh            # from the repository root
#
# - installs the Debian packages fullslam needs that are not installed yet
#   (non-interactive apt-get; through sudo when not root), the Python module's
#   included (pybind11, numpy, pytest, matplotlib for /usr/bin/python3);
# - configures and builds into build/ (Release unless CMAKE_BUILD_TYPE is set;
#   FULLSLAM_WERROR=ON makes warnings errors, as CI does);
# - runs the main job on the default data: online full SLAM (`fullslam run`:
#   EKF front end, graph solved every 100 steps) on data/sim_uniform.log,
#   printing its summary and writing both trajectories, both maps, the final
#   graph, summary.json, the plots and the HTML report into build/demo/run/;
#   then optimises the simulated Manhattan graph data/sim_manhattan.g2o
#   (build/demo/sim_manhattan.optimized.g2o and its JSON summary).
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(build-essential cmake ninja-build pkg-config
          libceres-dev libsuitesparse-dev libeigen3-dev libgoogle-glog-dev libgflags-dev
          libgtest-dev libgmock-dev libbenchmark-dev libcli11-dev nlohmann-json3-dev
          libboost-math-dev zlib1g-dev
          pybind11-dev python3-dev python3-pybind11 python3-numpy python3-pytest python3-matplotlib)
tools/install_packages.sh "${packages[@]}"

generator=()
if command -v ninja >/dev/null; then generator=(-G Ninja); fi
if [[ ! -f build/CMakeCache.txt ]]; then
  cmake -S . -B build "${generator[@]}" -DCMAKE_BUILD_TYPE="${CMAKE_BUILD_TYPE:-Release}" \
    -DFULLSLAM_WERROR="${FULLSLAM_WERROR:-OFF}"
else
  cmake build -DFULLSLAM_WERROR="${FULLSLAM_WERROR:-OFF}" > /dev/null
fi
cmake --build build --parallel "$(nproc)"

mkdir -p build/demo
# The main job: online full SLAM on the default simulated log, its plots and report.
build/tools/fullslam run data/sim_uniform.log -o build/demo/run --association jcbb --solve-every 100
build/tools/fullslam plot build/demo/run
# The offline optimiser on a simulated pose-landmark graph.
build/tools/fullslam optimize data/sim_manhattan.g2o -o build/demo/sim_manhattan.optimized.g2o \
  --json build/demo/summary.json
echo "quickstart: done; outputs in build/demo/ (report: build/demo/run/report.html). Next: ctest --test-dir build --output-on-failure"
