#!/usr/bin/env bash
# Configure, build and run the WHOLE test suite under AddressSanitizer + UndefinedBehaviorSanitizer
# (build-asan/, RelWithDebInfo, -DSTALK_SANITIZE=ON). Exits non-zero if the build or any test fails;
# a sanitizer finding is fatal, so it fails its test. Runs niced (the machine is shared).
# Usage: scripts/run-sanitizers.sh [extra ctest arguments, e.g. -R bond]
# Environment: STALK_ASAN_BUILD (build directory, default <repo>/build-asan), JOBS (default nproc).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${STALK_ASAN_BUILD:-$here/build-asan}"
jobs="${JOBS:-$(nproc)}"
start=$(date +%s)
nice -n 10 cmake -S "$here" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DSTALK_SANITIZE=ON >/dev/null
nice -n 10 cmake --build "$build" -j"$jobs"
built=$(date +%s)
cd "$build"
rc=0
nice -n 10 ctest --output-on-failure -j"$jobs" "$@" || rc=$?
end=$(date +%s)
echo "run-sanitizers: build $((built - start)) s, tests $((end - built)) s, exit $rc"
exit $rc
