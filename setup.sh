#!/usr/bin/env bash
# libct set-up on a fresh Debian 12 machine: installs the Debian packages it lacks, configures and builds.
#   ./setup.sh run    — then runs the main job on the embedded default scene (`ct demo`)
#   ./setup.sh test   — then runs the test suite, again built with AddressSanitizer + UBSan, and the
#                       find_package consumer test (.ci/run calls this)
#   ./setup.sh build  — set-up and build only
# Environment: BUILD_DIR (default build), JOBS (default nproc), CT_SKIP_ASAN=1 skips the sanitizer pass.
set -euo pipefail
cd "$(dirname "$0")"
mode=${1:-build}
case "$mode" in run|test|build) ;; *) echo "usage: $0 run|test|build" >&2; exit 2;; esac

# Each package has one job: see CMakeLists.txt. python3-scipy/skimage/tifffile/h5py produce the tests' peer
# references; matplotlib draws the benchmark plots; Open MPI lets `mpirun -n N ct batch` share the scans (CT_MPI).
packages=(
  cmake ninja-build g++ pkg-config git
  libeigen3-dev libopencv-dev libhdf5-dev libtiff-dev libcgal-dev libgmp-dev libmpfr-dev
  libomp-dev libgtest-dev libgmock-dev libbenchmark-dev
  libcli11-dev nlohmann-json3-dev libfmt-dev
  libopenmpi-dev openmpi-bin
  python3 python3-numpy python3-scipy python3-skimage python3-tifffile python3-h5py python3-matplotlib
)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

build=${BUILD_DIR:-build}
jobs=${JOBS:-$(nproc)}
# The test run needs no benchmarks (they are run by hand, see bench/RESULTS.md): leaving them out keeps CI short.
bench=ON
[ "$mode" = test ] && bench=OFF
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCT_BUILD_BENCH=$bench -DCT_MPI=ON
cmake --build "$build" -j "$jobs"

case "$mode" in
  run)
    "$build/apps/ct" demo
    ;;
  test)
    ctest --test-dir "$build" --output-on-failure -j "$jobs"
    if [ "${CT_SKIP_ASAN:-0}" != 1 ]; then
      # Same tests under AddressSanitizer + UndefinedBehaviorSanitizer (benchmarks and consumer test left out).
      # -O1 -g1 (line tables for the reports) compiles in half the time of -O2 -g (scene.cpp: 32 s vs 66 s).
      # With MPI as above: `mpiexec -n 2 ct batch` (AppBatchMpi, apps/ct/mpi_share.cpp) runs under the sanitizers
      # too; Open MPI's own start-up leaks are named in tests/support/lsan_openmpi.supp.
      cmake -S . -B "$build-asan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCT_SANITIZE=ON -DCT_MPI=ON \
            -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" \
            -DCT_BUILD_BENCH=OFF -DCT_CONSUMER_TEST=OFF -DCT_DATA_TEST=OFF
      cmake --build "$build-asan" -j "$jobs"
      # Left out there (they ran above in Release): the accuracy runs on large renders whose code paths smaller tests
      # cover under the sanitizers, and the 1-vs-2-thread rerun of the whole pipeline — 10× slower under ASan, they
      # were a third of its time (Analyze.SameForOneAndTwoThreads alone 40 s).
      # Also the command-line runs that repeat a whole analysis (AppAnalyze.WritesEveryTable… keeps that path there;
      # ct batch's failure and stop paths stay there through Batch.* and AppBatch.Sigint…); and the independent
      # renderer's Python tests (its scenes' paths run there through Floor.ContainerLessDense… and Contacts.Wall…).
      # The two extreme-shape pours (DemPour.ExtremeShape*: 0.6 s and 2 s of simulated time, 67 s and 86 s under ASan)
      # are physics checks on long runs; the same DEM code runs there through DemPour.SceneRoundTrip…, DemShear.*,
      # DemNeighbor.* and DemApp.*. Analyze.HeldInMemoryOrStreamedTheSame (two whole analyses, 44 s) keeps its held
      # path there through IoCommon.ReadWholeHoldsTheFile and AppAnalyze's --memory-limit runs.
      # EdgeProfile.AnalyzeReportsTheScansEdgeWidth (three analyses and a render, 58 s there): the edge width's code
      # runs there through the other EdgeProfile tests and every AppAnalyze run (the stage is on by default).
      # ArmCylinders.RigidRootsFromTheTruePose (24 fits, an accuracy comparison): the rigid-roots path runs there
      # through ArmCylinders.RigidRootsKeepStraightArmsStraight.
      # AppFloor's pour → synth --floor-thickness-mm → analyze → score stays in (14 s here): mark_floor and
      # truncated_floor run under the sanitizers.
      slow='^(Analyze\.(SameForOneAndTwoThreads|HeldInMemoryOrStreamedTheSame)|DemPour\.ExtremeShape.*|EdgeProfile\.AnalyzeReportsTheScansEdgeWidth|ArmCylinders\.RigidRootsFromTheTruePose|ArmsRendered\.(BentAlpha3p3GreyMeetsTargetAtD30|StraightAlpha10GreyGivesSmallTheta|BentAlpha10GreyMeetsTarget)|AppAnalyze\.AsksForLessRunsLess|AppSynth\.BendsFromTheContactForces|AppScore\.EqualsThePythonScorerOnThePour|AppSeries\..*|AppBatch\.FailedScanIsReportedTheOthersCompleteAndARerunSkipsThem|independent_.*)$'
      ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
        ctest --test-dir "$build-asan" --output-on-failure -j "$jobs" -E "$slow"
    fi
    ;;
esac
