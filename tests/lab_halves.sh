#!/usr/bin/env bash
# The two ctest entries of test_diagnose_lab select its cases by Catch test-name patterns; a case renamed
# or added so that no pattern (or both) matches it would silently drop out of the suite (or run twice).
# This checks that the two patterns together list every case exactly once.
# Usage: lab_halves.sh TEST_DIAGNOSE_LAB_EXE PATTERN_A PATTERN_B
set -euo pipefail
exe="$1"; a="$2"; b="$3"
list() { "$exe" --list-test-names-only "$@" || true; }  # Catch2 v2 exits with the number of names listed
all="$(list | sed '/^$/d' | sort)"
both="$( { list "$a"; list "$b"; } | sed '/^$/d' | sort)"
[ -n "$all" ] || { echo "FAIL: $exe lists no cases"; exit 1; }
if [ "$all" != "$both" ]; then
  echo "FAIL: the test_diagnose_lab halves do not list every case exactly once"
  diff <(echo "$all") <(echo "$both") || true
  exit 1
fi
echo "lab_halves: $(echo "$all" | wc -l) cases, each in one half"
