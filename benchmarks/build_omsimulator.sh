#!/usr/bin/env bash
# Build OMSimulator 3.0 from its sources, for benchmarks/interop.py (never run by CI; about
# 20 minutes on two cores). Arguments: the OMSimulator git repository, its 3rdParty git
# repository (the submodule, at the commit v3.0.0 pins) and the folder to build in:
#
#   benchmarks/build_omsimulator.sh OMSimulator.git OMSimulator-3rdParty.git /tmp/oms
#   python benchmarks/interop.py --omsimulator /tmp/oms/install/bin/OMSimulator
#
# Either repository may be bare (git --git-dir). Needs cmake >= 3.18, ninja, gcc, g++.
set -euo pipefail
[ $# -eq 3 ] || { echo "usage: $0 OMSIMULATOR_GIT THIRDPARTY_GIT OUT_FOLDER" >&2; exit 2; }
oms_git=$1 third_git=$2 out=$3
tag=v3.0.0
mkdir -p "$out/src"
# without its testsuite (not built here; a mirror may lack its large reference results)
git --git-dir="$oms_git" archive "$tag" -- . ":(exclude)testsuite" | tar -x -C "$out/src"
pinned=$(git --git-dir="$oms_git" ls-tree "$tag" 3rdParty | awk '{print $3}')
mkdir -p "$out/src/3rdParty"
git --git-dir="$third_git" archive "$pinned" | tar -x -C "$out/src/3rdParty"
cmake -S "$out/src" -B "$out/build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_INSTALL_PREFIX="$out/install" -DOM_OMS_ENABLE_PIP=OFF -DOM_OMS_ENABLE_TESTSUITE=OFF
cmake --build "$out/build" -j "$(nproc)" --target install
echo "built $out/install/bin/OMSimulator"
