#!/usr/bin/env bash
# CLI test of `stalk calibrate`: a tiny real calibration, its results.json validated against the
# JSON Schema in the repository, a resume that replays every evaluation, and bad input refused with
# exit code 2 and a message naming the file, the field and the rule.
set -euo pipefail
stalk="$1"; src="$2"
out="$(mktemp -d)"; trap 'rm -rf "$out"' EXIT
cfg="$src/tests/data/configs/tiny_calibration.json"
meas="$src/tests/data/measurements/tiny"
fail() { echo "FAIL: $*"; exit 1; }

"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c" --threads 1 -q > "$out/log1"
/usr/bin/python3 - "$out/c/results.json" "$src/apps/schemas/calibration-results.schema.json" <<'PY'
import json, sys, jsonschema
inst = json.load(open(sys.argv[1])); schema = json.load(open(sys.argv[2]))
jsonschema.validate(inst, schema)
assert inst["evaluations"] == 3 and len(inst["history"]) == 3, "3 evaluations expected"
assert inst["seeds"] == [1]
# the best point is the smallest objective of the history, and no worse than the start
objs = [h["objective"] for h in inst["history"]]
assert inst["best"]["objective"] == min(objs) and inst["best"]["objective"] <= objs[0], (inst["best"], objs)
print("results.json valid:", inst["nlopt"]["message"], inst["best"]["objective"])
PY
cp "$out/c/results.json" "$out/first_results.json"
test -s "$out/c/best_bending.csv" || fail "best_bending.csv missing"
test -f "$out/c/vtk/bending/particles.pvd" || fail "vtk series missing"
[ "$(wc -l < "$out/c/history.jsonl")" -eq 3 ] || fail "history must hold 3 lines"

# resume: everything replayed, the same best objective
"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c" --threads 1 -q --resume > "$out/log2"
grep -q "0 evaluations (+3 replayed)" "$out/log2" || fail "resume did not replay: $(cat "$out/log2")"
/usr/bin/python3 -c "
import json,sys
a=json.load(open('$out/c/results.json'))
f=json.load(open('$out/first_results.json'))
assert a['replayed']==3 and a['evaluations']==0, a['replayed']
assert a['best']['objective']==f['best']['objective'] and a['best']['parameters']==f['best']['parameters'], (a['best'], f['best'])
"
# resume after a fixed setting changed (the bonds' Poisson ratio): the history's evaluations were made with
# other inputs, so none is replayed and the run says so; a history without fingerprints (before session
# 20) is replayed unchecked, and says that
mkdir -p "$out/c_other" "$out/c_old"
cp "$out/c/history.jsonl" "$out/c_other/"
/usr/bin/python3 - "$cfg" "$out/other.json" "$out/c/history.jsonl" "$out/c_old/history.jsonl" <<'PY'
import json, sys
c = json.load(open(sys.argv[1])); c.setdefault("material", {}).setdefault("bond", {})["poisson"] = 0.25
json.dump(c, open(sys.argv[2], "w"))
with open(sys.argv[4], "w") as f:
    for line in open(sys.argv[3]):
        e = json.loads(line); assert len(e["inputs"]) == 16, e.get("inputs"); del e["inputs"]; f.write(json.dumps(e) + "\n")
PY
"$stalk" calibrate --cov 0.4 --config "$out/other.json" --measurements "$meas" --out "$out/c_other" --threads 1 -q --resume > "$out/log2b" 2> "$out/err2b"
grep -q "3 evaluations (+0 replayed)" "$out/log2b" && grep -q "3 evaluations in .* were made with another configuration" "$out/err2b" ||
  fail "resume with other inputs: $(cat "$out/log2b" "$out/err2b")"
"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c_old" --threads 1 -q --resume > "$out/log2c" 2> "$out/err2c"
grep -q "0 evaluations (+3 replayed)" "$out/log2c" && grep -q "3 evaluations in .* carry no inputs fingerprint" "$out/err2c" ||
  fail "resume of an old history: $(cat "$out/log2c" "$out/err2c")"

# replay another run's history (as a diagnose folder's calibration_history.jsonl) into a new folder: every
# evaluation copied and replayed, the new folder's history complete for its own --resume; lines made with
# other inputs are left out; naming the folder's own history is refused before anything is touched
cp "$out/c/history.jsonl" "$out/calibration_history.jsonl"
"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c_rep" --threads 1 -q --replay "$out/calibration_history.jsonl" > "$out/log2d" 2> "$out/err2d"
grep -q "0 evaluations (+3 replayed)" "$out/log2d" && grep -q "replay: 3 evaluations of .* copied into" "$out/err2d" ||
  fail "replay: $(cat "$out/log2d" "$out/err2d")"
cmp -s "$out/c/history.jsonl" "$out/c_rep/history.jsonl" || fail "the replayed history differs from its source"
"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c_rep" --threads 1 -q --resume > "$out/log2e"
grep -q "0 evaluations (+3 replayed)" "$out/log2e" || fail "resume after a replay: $(cat "$out/log2e")"
"$stalk" calibrate --cov 0.4 --config "$out/other.json" --measurements "$meas" --out "$out/c_rep2" --threads 1 -q --replay "$out/calibration_history.jsonl" > "$out/log2f" 2> "$out/err2f"
grep -q "3 evaluations (+0 replayed)" "$out/log2f" && grep -q "replay: 0 evaluations .*; 3 made with another configuration, data or CoV left out" "$out/err2f" ||
  fail "replay with other inputs: $(cat "$out/log2f" "$out/err2f")"
cp "$out/c_rep/history.jsonl" "$out/rep_before.jsonl"
set +e
"$stalk" calibrate --cov 0.4 --config "$cfg" --measurements "$meas" --out "$out/c_rep" --threads 1 -q --replay "$out/c_rep/history.jsonl" 2> "$out/err2g"; rc=$?
set -e
[ $rc -eq 2 ] && grep -q "own history" "$out/err2g" || fail "--replay of the folder's own history: rc $rc $(cat "$out/err2g")"
cmp -s "$out/rep_before.jsonl" "$out/c_rep/history.jsonl" || fail "a refused --replay changed the history"

# bad input: exit 2 with file, field and rule
set +e
"$stalk" calibrate --cov 1.5 --config "$cfg" --out "$out/x" 2> "$out/err1"; rc1=$?
printf '{"calibration": {"seeds": []}}' > "$out/bad.json"
"$stalk" calibrate --cov 0.4 --config "$out/bad.json" --out "$out/x" 2> "$out/err2"; rc2=$?
printf '{"calibration": {"local_algorithm": "LN_NOPE"}}' > "$out/bad2.json"
"$stalk" calibrate --cov 0.4 --config "$out/bad2.json" --out "$out/x" 2> "$out/err3"; rc3=$?
# without --cov the config's CoV is used, and it must be one value for the three strengths
printf '{"material": {"strength": {"cov_compressive": 0.2, "cov_tensile": 0.4, "cov_shear": 0.4}}}' > "$out/bad3.json"
"$stalk" calibrate --config "$out/bad3.json" --out "$out/x" 2> "$out/err4"; rc4=$?
set -e
[ $rc4 -eq 2 ] && grep -q "bad3.json: /material/strength/cov_compressive, cov_tensile and cov_shear differ" "$out/err4" ||
  fail "differing CoVs without --cov: rc $rc4 $(cat "$out/err4")"
test ! -e "$out/x" || fail "a refused calibration left $out/x behind"
[ $rc1 -eq 2 ] || fail "--cov 1.5 must exit 2 (got $rc1)"
[ $rc2 -eq 2 ] && grep -q "bad.json: /calibration/seeds" "$out/err2" || fail "empty seeds: $(cat "$out/err2")"
[ $rc3 -eq 2 ] && grep -q "bad2.json: /calibration/local_algorithm" "$out/err3" && grep -q "LN_NOPE" "$out/err3" || fail "bad algorithm: $(cat "$out/err3")"
# study over two CoVs with a tiny budget, then its report
/usr/bin/python3 - "$cfg" "$out/study.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1])); c["calibration"]["covs"] = [0.0, 0.4]; c["calibration"]["local_evaluations"] = 2
json.dump(c, open(sys.argv[2], "w"))
PY
"$stalk" study --config "$out/study.json" --measurements "$meas" --out "$out/s" --threads 1 -q > "$out/log3"
test -s "$out/s/study.md" || fail "study.md missing"
/usr/bin/python3 - "$out/s/study.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
assert [r["cov"] for r in s["rows"]] == [0.0, 0.4], s["rows"]
# the overall best CoV is the row with the smallest reported objective
best = min(s["rows"], key=lambda r: r["objective"])
assert s["best_cov"]["overall"] == best["cov"], (s["best_cov"], [(r["cov"], r["objective"]) for r in s["rows"]])
assert abs(s["measured_cutting_work"]["mean_J"] - 1.0) < 1e-12
PY
grep -q "| 0.4 |" "$out/s/study.md" || fail "study.md lacks the CoV 0.4 row"
"$stalk" report --in "$out/s" -q
for f in study_cutting_work study_errors strength_distributions fit_bending_cov0.40; do
  test -s "$out/s/plots/$f.png" && test -s "$out/s/plots/$f.svg" || fail "plot $f missing"
done
test -s "$out/s/report.html" || fail "report.html missing"
# the data the cutting-work plot shows are those of study.json
/usr/bin/python3 - "$out/s/study.json" "$out/s/plots/study.dat" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
rows = [list(map(float, l.split())) for l in open(sys.argv[2]) if not l.startswith("#")]
for r, d in zip(s["rows"], rows):
    assert abs(d[0] - r["cov"]) < 1e-12 and abs(d[1] - r["cutting"]["work_mean_J"]) <= 1e-9 * abs(d[1]) + 1e-12, (d, r)
PY
# ensemble at the calibrated parameters, its report, and the plot data against the HDF5 file
"$stalk" ensemble --from "$out/c/results.json" --config "$cfg" --measurements "$meas" --members 4 --out "$out/e" --threads 1 -q > "$out/log4"
test -s "$out/e/ensemble.h5" && test -s "$out/e/ensemble.json" || fail "ensemble outputs missing"
stray=$(ls -A "$out/e" | grep -E '\.(new|tmp)\.' || true)
[ -z "$stray" ] || fail "ensemble left staging files: $stray"
# the seed scatter's correlation length per curve test: a length in the test's unit, at least 0
/usr/bin/python3 - "$out/e/ensemble.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))["scatter_correlation_length"]
assert set(j) == {"bending", "compression"}, j
assert j["bending"]["unit"] == "m" and j["compression"]["unit"] == "1", j
for t, v in j.items():
    assert v["pairs"] > 0 and (v["value"] is None or v["value"] >= 0) and isinstance(v["reached"], bool), (t, v)
PY
"$stalk" report --in "$out/e" -q
test -s "$out/e/plots/band_bending.png" || fail "band plot missing"
h5dump -m '%.17g' -d /bending/mean -y -w 0 "$out/e/ensemble.h5" > "$out/mean.txt"
/usr/bin/python3 - "$out/mean.txt" "$out/e/plots/band_bending.dat" <<'PY'
import re, sys
txt = open(sys.argv[1]).read()
data = txt[txt.index("DATA {") + 6: txt.rindex("}")]
h5 = [float(v) for v in re.findall(r"[-+0-9.eE]+", data.split("}")[0])]
dat = [float(l.split()[1]) for l in open(sys.argv[2]) if not l.startswith("#")]
assert len(h5) == len(dat) and len(h5) > 0, (len(h5), len(dat))
for a, b in zip(h5, dat):
    assert abs(a - b) <= 1e-8 * max(1.0, abs(a)), (a, b)
print("plot data == HDF5 data:", len(h5), "points")
PY
# the modulus and the softening fitted as well (five parameters): results.json valid against the schema,
# the parameters by name, the history's five values each; ensemble --from (the folder) runs at them (its recorded
# parameters are the calibration's), report's table names them
/usr/bin/python3 - "$cfg" "$out/fit5.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1])); c["calibration"]["local_evaluations"] = 2
c["calibration"]["fit_modulus"] = True; c["calibration"]["fit_softening"] = True
c.setdefault("material", {}).setdefault("bond", {})["softening"] = 2.0
json.dump(c, open(sys.argv[2], "w"))
PY
"$stalk" calibrate --cov 0.4 --config "$out/fit5.json" --measurements "$meas" --out "$out/c5" --threads 1 -q > "$out/log5a"
grep -q "softening " "$out/log5a" && grep -q "E " "$out/log5a" || fail "calibrate does not print E and softening: $(cat "$out/log5a")"
"$stalk" ensemble --from "$out/c5" --measurements "$meas" --members 2 --out "$out/e5" --threads 1 -q > "$out/log5b"
"$stalk" report --in "$out/c5" -q
/usr/bin/python3 - "$out/c5/results.json" "$src/apps/schemas/calibration-results.schema.json" "$out/e5/ensemble.json" "$out/c5/report.md" <<'PY'
import json, sys, jsonschema
r = json.load(open(sys.argv[1])); jsonschema.validate(r, json.load(open(sys.argv[2])))
p = r["best"]["parameters"]
assert sorted(p) == ["E_Pa", "S_C_Pa", "S_S_Pa", "S_T_Pa", "softening"], p
assert all(len(h["params_Pa"]) == 5 and len(h["theta"]) == 5 for h in r["history"])
# the start: the configured softening and modulus (exp(log x): to round-off)
assert abs(r["history"][0]["params_Pa"][4] / 2.0 - 1) < 1e-12, r["history"][0]
assert abs(r["history"][0]["params_Pa"][3] / r["inputs"]["config"]["material"]["bond"]["youngs_modulus_Pa"] - 1) < 1e-12
best = min(r["history"], key=lambda h: h["objective"])
assert best["params_Pa"] == [p["S_C_Pa"], p["S_T_Pa"], p["S_S_Pa"], p["E_Pa"], p["softening"]], (best, p)
e = json.load(open(sys.argv[3]))["inputs"]
assert e["parameters"] == p, (e["parameters"], p)
assert e["config"]["calibration"]["fit_softening"] is True  # the calibration's recorded configuration
md = open(sys.argv[4]).read()
assert "| E [MPa] | softening [-] |" in md, md[:800]
print("five parameters: results.json valid, ensemble at", p)
PY
# the study table shows the fitted modulus and softening: header and every row with as many cells
"$stalk" study --config "$out/fit5.json" --cov 0.4 --measurements "$meas" --out "$out/s5" --threads 1 -q > "$out/log5c"
/usr/bin/python3 - "$out/s5/study.md" "$out/s5/study.json" <<'PY'
import json, sys
lines = [l for l in open(sys.argv[1]) if l.startswith("|")]
assert "| S_S [MPa] | E [MPa] | softening | J |" in lines[0], lines[0]
assert all(l.count("|") == lines[0].count("|") for l in lines), lines
row = [c.strip() for c in lines[2].split("|")[1:-1]]
p = json.load(open(sys.argv[2]))["rows"][0]["parameters"]
assert abs(float(row[5]) / p["softening"] - 1) < 5e-3 and abs(float(row[4]) * 1e6 / p["E_Pa"] - 1) < 5e-3, (row, p)
print("study.md with E and softening:", row[4], row[5])
PY
# diagnose from the calibration folder (a small screening so CI can afford it), its report, bad input
cat > "$out/diag.json" <<'JSON'
{"diagnosis": {"seeds": [1], "noise_members": 4, "refit_iterations": 1, "candidates": ["compliance", "seating"],
               "polish": false, "mc_draws": 200}}
JSON
/usr/bin/python3 - "$cfg" "$out/diag.json" "$out/diag_cfg.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1])); c.update(json.load(open(sys.argv[2]))); json.dump(c, open(sys.argv[3], "w"))
PY
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d" --threads 1 -q > "$out/log5" || fail "diagnose failed"
/usr/bin/python3 - "$out/diag_cfg.json" "$out/other_diag.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1])); c.setdefault("material", {}).setdefault("bond", {})["poisson"] = 0.25
json.dump(c, open(sys.argv[2], "w"))
PY
/usr/bin/python3 - "$out/d/diagnosis.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
assert d["schema_version"] == "stalk-diagnosis/1"
assert {c["effect"] for c in d["rounds"][0]["candidates"]} == {"compliance", "seating"}
for c in d["rounds"][0]["candidates"]:
    assert 0 <= c["p"] <= 1 and 0 <= c["p_adjusted"] <= 1 and c["rank"] in (1, 2)
assert bool(d["found"]) == (d["conclusion"] != "no effect found"), (d["found"], d["conclusion"])
assert set(d["initial"]["errors"]) == {"bending", "compression", "cutting"}
# each test's rows and their worth as independent rows under Sigma: at least 1 (one row), at most the rows
for t, e in d["noise"]["tests"].items():
    assert e["rows"] == d["rows"]["test"].count(t) and 1 - 1e-9 <= e["effective_rows"] <= e["rows"] + 1e-9, (t, e)
# the refit record: none for the calibrated model (no refit made it), one for every round's refit
assert "refit" in d["calibrated"] and d["calibrated"]["refit"] is None
for r in d["rounds"]:
    if "delta_bic" in r:
        f = r["after"]["refit"]
        assert f["iterations"] >= 1 and f["step"] >= 0 and f["stayed_at_start"] == (f["step"] < 1e-6) and f["status"], f
PY
test -s "$out/d/residual_bending.csv" && test -s "$out/d/plots/diagnosis_residual_bending.png" || fail "diagnose outputs missing"
interrupt() {  # interrupt SIGNAL DELAY LOG COMMAND...: the exit code of COMMAND after SIGNAL at DELAY s
  local sig="$1" delay="$2" log="$3"; shift 3
  "$@" > "$log" 2>&1 & local pid=$!
  sleep "$delay"; kill -"$sig" "$pid"
  local t0=$SECONDS rc=0; wait "$pid" || rc=$?
  [ $((SECONDS - t0)) -le 10 ] || fail "$1 took $((SECONDS - t0)) s to stop after SIG$sig"
  return $rc
}
# an end-to-end run stopped by a signal keeps its calibration evaluations beside its folder (here two
# replayed ones and whatever it ran after them; the signal comes in the third evaluation or in the
# diagnosis), and a second stop adds to that file without losing a line
head -2 "$out/c/history.jsonl" > "$out/two.jsonl"
kept="$out/d_e2e.calibration_history.jsonl"
rc11=0; interrupt TERM 3 "$out/log11" "$stalk" diagnose --cov 0.4 --config "$out/diag_cfg.json" --measurements "$meas" \
  --replay "$out/two.jsonl" --out "$out/d_e2e" --threads 1 -q || rc11=$?
[ "$rc11" -eq 130 ] && grep -q "calibration evaluations kept in $kept" "$out/log11" && test ! -e "$out/d_e2e" ||
  fail "end-to-end diagnose after SIGTERM: rc $rc11 $(cat "$out/log11")"
head -2 "$kept" | cmp -s - "$out/two.jsonl" || fail "the kept history lost the replayed evaluations"
cp "$kept" "$out/kept_first.jsonl"
rc12=0; interrupt TERM 1 "$out/log12" "$stalk" diagnose --cov 0.4 --config "$out/diag_cfg.json" --measurements "$meas" \
  --replay "$kept" --out "$out/d_e2e" --threads 1 -q || rc12=$?
[ "$rc12" -eq 130 ] || fail "second end-to-end diagnose after SIGTERM: rc $rc12 $(cat "$out/log12")"
head -n "$(wc -l < "$out/kept_first.jsonl")" "$kept" | cmp -s - "$out/kept_first.jsonl" || fail "a second stop lost kept evaluations"
[ "$(wc -l < "$kept")" -le 3 ] && [ -z "$(sort "$kept" | uniq -d)" ] || fail "a second stop repeated kept evaluations: $(wc -l < "$kept") lines"
# end to end with the calibration replayed from the kept history: the same calibrated point, so the same
# diagnosis as --from, and the kept file, now inside the folder's calibration_history.jsonl, is removed;
# --replay beside --from is refused (no calibration is run there)
"$stalk" diagnose --cov 0.4 --config "$out/diag_cfg.json" --measurements "$meas" --replay "$kept" \
  --out "$out/d_e2e" --threads 1 -q > "$out/log5b" 2> "$out/err5b" || fail "end-to-end diagnose with --replay: $(cat "$out/err5b")"
grep -q "replay: [23] evaluations of .* copied into" "$out/err5b" || fail "end-to-end --replay: $(cat "$out/err5b")"
test ! -e "$kept" || fail "the kept history was not removed after a complete run replayed it"
/usr/bin/python3 - "$out/c/history.jsonl" "$out/d_e2e/calibration_history.jsonl" <<'PY' || fail "the end-to-end history differs from calibrate's"
import json, sys
a, b = ([json.loads(l) for l in open(f)] for f in sys.argv[1:])
for e in a + b: e.pop("seconds")  # an evaluation run again takes another time, nothing else differs
assert a == b, (a, b)
PY
/usr/bin/python3 - "$out/d/diagnosis.json" "$out/d_e2e/diagnosis.json" <<'PY'
import json, sys
a, b = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
cal = b["inputs"]["calibration"]
assert cal["evaluations"] + cal["replayed"] == 3 and cal["replayed"] >= 2, cal
assert b["inputs"]["parameters_Pa"] == a["inputs"]["parameters_Pa"], (a["inputs"], b["inputs"])
for k in ("initial", "rounds", "found", "conclusion"):
    assert a[k] == b[k], k
PY
set +e
"$stalk" diagnose --from "$out/c" --replay "$out/c/history.jsonl" --out "$out/d_bad" 2> "$out/err5c"; rc=$?
set -e
[ "$rc" -eq 2 ] && grep -q "replay .* goes with an end-to-end run" "$out/err5c" && test ! -e "$out/d_bad" ||
  fail "--replay with --from: rc $rc $(cat "$out/err5c")"
"$stalk" report --in "$out/d" -q && grep -q "Diagnosis" "$out/d/report.md" && grep -q "Evidence per test" "$out/d/report.md" || fail "report lacks the diagnosis"
# Ctrl-C / SIGTERM: the run stops within one poll (about 1 % of one test), exits 130, leaves no
# temporary folder and keeps the complete results already in --out (this diagnosis takes about 24 s on
# one core of the development machine, the ensemble about 8 s: the signal comes after 3 and 2 s)
sum_before="$(sha256sum "$out/d/diagnosis.json")"
# (the folder's simulations are moved out first: the same command would reuse them and finish at once)
mv "$out/d/diagnosis_runs.jsonl" "$out/full_runs.jsonl"
rc9=0; interrupt TERM 3 "$out/log9" "$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" \
  --out "$out/d" --threads 1 -q || rc9=$?
[ "$rc9" -eq 130 ] && grep -q "interrupted" "$out/log9" || fail "diagnose after SIGTERM: rc $rc9 $(cat "$out/log9")"
[ "$(sha256sum "$out/d/diagnosis.json")" = "$sum_before" ] || fail "an interrupted diagnose changed the previous diagnosis.json"
# the diagnosis's simulations: a run stopped once some have ended keeps them beside its folder, the same
# command run again reuses them and runs only the rest, with the same diagnosis as the uninterrupted run
# (whose simulations were in d/diagnosis_runs.jsonl, now full_runs.jsonl); --runs reuses another folder's, and simulations made
# with other inputs are not used
runs_kept="$out/d_r.diagnosis_runs.jsonl"
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d_r" --threads 1 -q \
  > "$out/log13" 2>&1 & pid=$!
for _ in $(seq 600); do [ "$(cat "$runs_kept" 2>/dev/null | wc -l)" -ge 5 ] && break; sleep 0.1; done
kill -TERM "$pid" 2> /dev/null || true; rc13=0; wait "$pid" || rc13=$?
n_kept="$(cat "$runs_kept" 2>/dev/null | wc -l)"
[ "$rc13" -eq 130 ] && [ "$n_kept" -ge 5 ] && grep -q "$n_kept diagnosis simulations kept in $runs_kept" "$out/log13" && test ! -e "$out/d_r" ||
  fail "a stopped diagnose did not keep its simulations: rc $rc13, $n_kept lines, $(cat "$out/log13")"
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d_r" --threads 1 \
  > /dev/null 2> "$out/err13" || fail "diagnose after a stop: $(cat "$out/err13")"
grep -q "$n_kept simulations found in $runs_kept (a stopped run's): they are not run again" "$out/err13" && test ! -e "$runs_kept" ||
  fail "the kept simulations were not reused: $(cat "$out/err13")"
cp -r "$out/d_r" "$out/d_resumed"
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d_again" --threads 1 \
  --runs "$out/full_runs.jsonl" > /dev/null 2> "$out/err14" || fail "diagnose --runs: $(cat "$out/err14")"
grep -q "diagnose: 0 simulations run" "$out/err14" || fail "diagnose --runs ran simulations: $(cat "$out/err14")"
"$stalk" diagnose --from "$out/c" --config "$out/other_diag.json" --measurements "$meas" --out "$out/d_other" --threads 1 \
  --runs "$out/full_runs.jsonl" > /dev/null 2> "$out/err15" || fail "diagnose --runs, other inputs: $(cat "$out/err15")"
# the same command into a complete folder reuses the folder's simulations; a --runs file that holds no
# simulation is refused (exit 2, the option, the file and the rule), the folder untouched
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d_r" --threads 1 \
  > /dev/null 2> "$out/err16" || fail "diagnose into its own folder: $(cat "$out/err16")"
grep -q "diagnose: 0 simulations run" "$out/err16" || fail "diagnose into its own folder ran simulations: $(cat "$out/err16")"
set +e
"$stalk" diagnose --from "$out/c" --config "$out/diag_cfg.json" --measurements "$meas" --out "$out/d_r" --threads 1 \
  --runs "$out/c/history.jsonl" > /dev/null 2> "$out/err17"; rc17=$?
set -e
[ "$rc17" -eq 2 ] && grep -q -- "--runs: $out/c/history.jsonl line 1: not a simulation of a diagnosis" "$out/err17" &&
  test -s "$out/d_r/diagnosis_runs.jsonl" || fail "a --runs file of another kind: rc $rc17 $(cat "$out/err17")"
cp "$out/full_runs.jsonl" "$out/d/diagnosis_runs.jsonl"
/usr/bin/python3 - "$out/d" "$out/d_resumed" "$out/d_again" "$out/d_other" "$n_kept" "$out/err15" <<'PY' || fail "the diagnosis with reused simulations differs"
import json, sys
full, resumed, again, other = ([json.loads(l) for l in open(d + "/diagnosis_runs.jsonl")] for d in sys.argv[1:5])
a, b, c = (json.load(open(d + "/diagnosis.json")) for d in sys.argv[1:4])
n = a["simulations"]["run"]
assert n == len(full) > int(sys.argv[5]) and a["simulations"]["reused"] == 0, a["simulations"]
assert b["simulations"] == {"run": n - int(sys.argv[5]), "reused": int(sys.argv[5]), "file": "diagnosis_runs.jsonl"}, b["simulations"]
assert c["simulations"]["run"] == 0 and c["simulations"]["reused"] == n, c["simulations"]
# the same simulations, each once, whatever was reused (the stopped run's first, then the rest)
key = lambda e: json.dumps({k: e[k] for k in e}, sort_keys=True)
assert sorted(map(key, full)) == sorted(map(key, resumed)) == sorted(map(key, again)), "different simulation sets"
for x in (b, c):
    for k in a:
        if k not in ("command", "simulations", "wall_seconds"):
            assert a[k] == x[k], k
# the Poisson ratio changed: none of the old simulations is used or copied in (this run's "reused" are
# simulations it asked for twice), and the old ones are named as not used
o = json.load(open(sys.argv[4] + "/diagnosis.json"))["simulations"]
assert o["run"] == len(other) > 0 and all(e["inputs"] != full[0]["inputs"] for e in other), o
assert ("%d simulations made with other inputs" % n) in open(sys.argv[6]).read()
PY
rc10=0; interrupt INT 2 "$out/log10" "$stalk" ensemble --config "$cfg" --measurements "$meas" --out "$out/e_int" --members 30 --threads 2 -q || rc10=$?
[ "$rc10" -eq 130 ] || fail "ensemble after SIGINT: rc $rc10 $(cat "$out/log10")"
test ! -e "$out/e_int" || fail "an interrupted ensemble left $out/e_int"
ls "$out" | grep -q '\.tmp\.' && fail "an interrupted run left a temporary folder: $(ls "$out")"
echo '{"schema_version": "other"}' > "$out/notcal.json"
set +e
"$stalk" diagnose --from "$out/notcal.json" --out "$out/d2" 2> "$out/err5"; rc5=$?
"$stalk" diagnose --out "$out/d3" 2> "$out/err6"; rc6=$?
set -e
[ "$rc5" -eq 2 ] && grep -q "notcal.json: /schema_version must be" "$out/err5" || fail "diagnose bad --from: rc $rc5 $(cat "$out/err5")"
[ "$rc6" -eq 2 ] && grep -q "needs --from" "$out/err6" || fail "diagnose without --from/--cov: rc $rc6"
# make-synthetic refuses to replace a folder that is not a measured set and keeps the truth out of the data
mkdir -p "$out/precious" && echo keep > "$out/precious/file"
set +e
"$stalk" make-synthetic --config "$cfg" --out "$out/precious" --specimens 2 -q 2> "$out/err7"; rc7=$?
"$stalk" make-synthetic --config "$cfg" --out "$out/syn" --truth "$out/syn/truth.json" --specimens 2 -q 2> "$out/err8"; rc8=$?
set -e
[ "$rc7" -eq 2 ] && test -s "$out/precious/file" || fail "make-synthetic replaced a foreign folder (rc $rc7)"
[ "$rc8" -eq 2 ] && grep -q "must not lie inside the data folder" "$out/err8" || fail "truth inside the data accepted (rc $rc8)"
# make-synthetic --specimen-curves: one file per specimen, and `measurements` reads them back as the set's curves
"$stalk" make-synthetic --config "$cfg" --out "$out/syn_spec" --specimens 3 --specimen-curves -q
test -s "$out/syn_spec/specimens/bending_03.csv" && test -s "$out/syn_spec/specimens/compression_03.csv" \
  && test ! -e "$out/syn_spec/bending.csv" || fail "make-synthetic --specimen-curves: files $(ls -R "$out/syn_spec")"
"$stalk" measurements --in "$out/syn_spec" > "$out/meas.txt" || fail "measurements on a specimen set: rc $?"
grep -q "from 3 specimen files" "$out/meas.txt" || fail "measurements: $(cat "$out/meas.txt")"
"$stalk" measurements --in "$out/syn_spec" --json > "$out/meas.json"
quiet_out="$("$stalk" measurements --in "$out/syn_spec" -q)" || fail "measurements -q: rc $?"
[ -z "$quiet_out" ] || fail "measurements -q printed: $quiet_out"
/usr/bin/python3 - "$out/meas.json" <<'PY' || fail "measurements --json on a specimen set"
import json, sys
j = json.load(open(sys.argv[1]))
for t in ("bending", "compression"):
    d = j["tests"][t]
    assert d["n_specimens"] == 3 and d["n_specimens_from"] == "specimen files", d
    assert len(d["specimens"]["files"]) == 3, d
    # without correlation the rows are worth themselves; with it, fewer
    assert 1 <= d["effective_rows"] <= d["rows"], d
PY
# a set naming one specimen file is refused: the file, the JSON pointer and the rule, exit 2
/usr/bin/python3 - "$out/syn_spec/set.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
j["tests"]["bending"]["specimens"] = j["tests"]["bending"]["specimens"][:1]
json.dump(j, open(sys.argv[1], "w"))
PY
set +e
"$stalk" measurements --in "$out/syn_spec" 2> "$out/err11"; rc11=$?
set -e
[ "$rc11" -eq 2 ] && grep -q "syn_spec/set.json: /tests/bending/specimens: must be an array of at least 2" "$out/err11" \
  || fail "one specimen file accepted: rc $rc11 $(cat "$out/err11")"
echo "cli_calibrate: all checks passed"
