#!/usr/bin/env bash
# The fuller proof of the residual loop (issue 6): for every effect of the library, measurements made by
# the toolkit with that effect hidden in them (specimen seeds the diagnosis never uses, 1 % noise), then
# `stalk diagnose` end to end (NLopt calibration of the strengths first, then screening and refit), and
# a null case without any effect repeated over several noise seeds (false alarms).
# Writes OUT/<case>/{data,truth.json,diagnosis/} and OUT/summary.md.
#
#   examples/diagnose_study.sh [OUT] [STALK]        (defaults: diagnose-study, build/apps/stalk)
#   CASES="compliance softening null_21" examples/diagnose_study.sh ...   (a subset)
#   SPECIMEN_CURVES=1 examples/diagnose_study.sh ...   (the data as one file per specimen: the loader takes
#                                                      their mean, sd and correlation length)
#   FALLBACK_CANDIDATES=1 examples/diagnose_study.sh ...  (/diagnosis/fallback_candidates: after a refused
#                                                      choice, refit the next significant candidate; with
#                                                      SPECIMEN_CURVES=1 softening is found only so)
#
# Cost: about 2-4 minutes per case on 2 cores with the small specimen of examples/diagnose_study.json.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-diagnose-study}"
stalk="${2:-build/apps/stalk}"
cfg="$here/diagnose_study.json"
mkdir -p "$out"
if [ -n "${FALLBACK_CANDIDATES:-}" ]; then  # the example's configuration with the fallback set, kept beside the results
  /usr/bin/python3 - "$cfg" "$out/diagnose_study.json" "$FALLBACK_CANDIDATES" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
c.setdefault("diagnosis", {})["fallback_candidates"] = int(sys.argv[3])
json.dump(c, open(sys.argv[2], "w"), indent=2)
PY
  cfg="$out/diagnose_study.json"
fi
declare -A size=(
  [compliance]=5e-6 [seating]=6e-4 [bond_damping]=1.0 [softening]=10 [pith]=0.06 [tool_friction]=0.7 [gravity]=1
  [transverse_stiffness]=-1.0 [transverse_strength]=-1.0
)
summary="$out/summary.md"
{
  echo "# diagnose study ($(date -u +%Y-%m-%d), $("$stalk" --version 2>/dev/null || echo stalk))"
  echo
  echo "| case | hidden | ranked first (round 1) | found | error before (worst curve) | error after | seconds |"
  echo "|---|---|---|---|---|---|---|"
} > "$summary"
run_case() {  # name, effect args...
  local name="$1"; shift
  local dir="$out/$name"
  rm -rf "$dir"; mkdir -p "$dir"
  "$stalk" make-synthetic --config "$cfg" --cov 0.2 --out "$dir/data" --truth "$dir/truth.json" \
      --specimens 6 --first-seed 201 --noise 0.01 --noise-seed "${NOISE_SEED:-11}" \
      --bending-travel 0.003 --compression-deflection 0.3 ${SPECIMEN_CURVES:+--specimen-curves} "$@" -q
  local t0=$SECONDS
  "$stalk" diagnose --config "$cfg" --measurements "$dir/data" --cov 0.2 --out "$dir/diagnosis" > "$dir/diagnose.log" 2>&1
  local dt=$((SECONDS - t0))
  /usr/bin/python3 - "$dir" "$name" "$dt" "$*" >> "$summary" <<'PY'
import json, sys
d = json.load(open(sys.argv[1] + "/diagnosis/diagnosis.json"))
def worst(s):
    return max(v["error"] for k, v in s["errors"].items() if k != "cutting")
c = d["rounds"][0]["candidates"][0] if d["rounds"] else None
first = "-" if c is None else f"{c['effect']} (t {c['score_t']:.2f}, p_adj {c['p_adjusted']:.3g})"
print(f"| {sys.argv[2]} | {sys.argv[4] or 'none'} | {first} | {d['conclusion']} | {worst(d['initial']):.4f} | {worst(d['final']):.4f} | {sys.argv[3]} |")
PY
}
cases="${CASES:-compliance seating bond_damping softening pith tool_friction gravity transverse_stiffness transverse_strength two_effects null_21 null_22 null_23 null_24 null_25}"
for c in $cases; do
  case "$c" in
    two_effects) run_case two_effects --effect compliance=5e-6 --effect seating=6e-4 ;;
    null_*) NOISE_SEED="${c#null_}" run_case "$c" ;;
    *) run_case "$c" --effect "$c=${size[$c]}" ;;
  esac
done
cat "$summary"
