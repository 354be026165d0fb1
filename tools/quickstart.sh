#!/usr/bin/env bash
# Quick start, step 1: install what is missing, build, run the main job.
#
#   tools/quickstart.sh            # from the repository root
#
# - installs the Debian packages fullslam needs that are not installed yet
#   (non-interactive apt-get; through sudo when not root);
# - configures and builds into build/ (Release unless CMAKE_BUILD_TYPE is set;
#   FULLSLAM_WERROR=ON makes warnings errors, as CI does);
# - runs the main job on the default data: optimises the simulated
#   Manhattan run data/sim_manhattan.g2o into build/demo/ (optimised graph and
#   JSON summary), and runs the EKF baseline on data/sim_uniform.log with its
#   plots and HTML report (build/demo/ekf_sim_uniform/report.html).
set -euo pipefail
cd "$(dirname "$0")/.."

packages=(build-essential cmake ninja-build pkg-config
          libceres-dev libsuitesparse-dev libeigen3-dev libgoogle-glog-dev libgflags-dev
          libgtest-dev libgmock-dev libbenchmark-dev libcli11-dev nlohmann-json3-dev
          libboost-math-dev)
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
build/tools/fullslam optimize data/sim_manhattan.g2o -o build/demo/sim_manhattan.optimized.g2o \
  --json build/demo/summary.json
# The EKF baseline on a simulated run, with its plots and HTML report.
build/tools/fullslam ekf data/sim_uniform.log -o build/demo/ekf_sim_uniform --association jcbb
build/tools/fullslam plot build/demo/ekf_sim_uniform
echo "quickstart: done; outputs in build/demo/ (report: build/demo/ekf_sim_uniform/report.html). Next: ctest --test-dir build --output-on-failure"
