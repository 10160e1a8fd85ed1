#!/usr/bin/env bash
# CLI test of `stalk simulate`, `stalk convergence` and their `stalk report`: one real compression test
# of the default specimen, its files checked against each other (run.json against curve.csv and
# breaks.csv, the energy terms against their totals) and the energy balance against a bound, the
# report's plot data against curve.csv and breaks.csv, and bad input refused with exit code 2, a message
# naming the file, the field and the rule, and nothing left behind.
set -euo pipefail
stalk="$1"
out="$(mktemp -d)"; trap 'rm -rf "$out"' EXIT
fail() { echo "FAIL: $*"; exit 1; }

"$stalk" simulate --test compression --out "$out/s" --vtk-frames 3 --threads 1 -q
for f in curve.csv run.json breaks.csv vtk/particles.pvd vtk/bonds.pvd; do test -s "$out/s/$f" || fail "simulate: $f missing"; done
stray=$(ls -A "$out" | grep -v '^s$' || true)
[ -z "$stray" ] || fail "simulate left staging folders: $stray"
/usr/bin/python3 - "$out/s" <<'PY'
import csv, json, os, re, sys
d = sys.argv[1]
run = json.load(open(os.path.join(d, "run.json")))
rows = [r for r in csv.reader(l for l in open(os.path.join(d, "curve.csv")) if not l.startswith("#"))]
head, rows = rows[0], [[float(v) for v in r] for r in rows[1:]]
assert head[:3] == ["deflection [1]", "force [N]", "branch"], head
assert len(rows) == run["results"]["curve_samples"], (len(rows), run["results"]["curve_samples"])
# the peak run.json reports is the largest force of the loading branch curve.csv holds (curve.csv prints
# 10 significant digits: relative 1e-9)
load = [r for r in rows if r[2] == 0]
peak = max(load, key=lambda r: r[1])
assert abs(peak[1] - run["results"]["peak_force_N"]) <= 1e-9 * peak[1], (peak, run["results"])
assert abs(peak[0] - run["results"]["peak_x"]) <= 1e-9, (peak, run["results"])
# both branches are there, the deflection rises on loading and falls on unloading
unload = [r for r in rows if r[2] == 1]
assert load and unload and rows.index(unload[0]) == len(load), "loading first, then unloading"
assert all(b[0] >= a[0] for a, b in zip(load, load[1:])) and all(b[0] <= a[0] for a, b in zip(unload, unload[1:]))
# conservation of energy, from the account's own terms: work in = stored + dissipated + balance error; a
# damped press test at its default step closes to a few per cent of the work in (measured in session 18:
# bending 1.4 %, this compression 3.7 %; the integration error of the dissipation terms at 0.39 of the
# critical step), 5 % bounds it
e = run["energy"]
assert abs(e["work_in"] - (e["work_tools"] + e["work_external"] + e["work_constraints"])) <= 1e-9 * e["work_in"], e
parts = ["local_damping", "viscous_damping", "bond_damping", "contact_damping", "friction", "rolling_friction", "broken_bonds"]
assert abs(e["stored"] - (e["kinetic"] + e["bond_strain"] + e["contact_elastic"] + e["gravity_potential"])) <= 1e-9 * e["work_in"], e
diss = sum(e[p] for p in parts)
assert abs(diss - e["dissipated"]) <= 1e-6 * e["dissipated"], (diss, e["dissipated"])
bal = e["work_in"] - (e["stored"] - e["initial"]) - e["dissipated"]
assert abs(bal - e["balance_error"]) <= 1e-9 * e["work_in"], (bal, e)
assert abs(bal) <= 0.05 * e["work_in"], (bal, e)
# breaks.csv holds every break run.json counts, and by mode
modes = [l.rstrip("\n").split(",")[7] for l in open(os.path.join(d, "breaks.csv")) if l[0].isdigit()]
assert len(modes) == run["breaks"]["count"] > 0, (len(modes), run["breaks"])
for m, n in run["breaks"]["by_mode"].items(): assert modes.count(m) == n, (m, n)
# the VTK series indexes three frames whose files exist
pvd = open(os.path.join(d, "vtk", "particles.pvd")).read()
frames = re.findall(r'file="([^"]+)"', pvd)
assert len(frames) == 3 and all(os.path.exists(os.path.join(d, "vtk", f)) for f in frames), frames
print("simulate: peak %.1f N at %.3f D, %d breaks, energy balance %.2f %%" % (peak[1], peak[0], len(modes), 100 * bal / e["work_in"]))
PY

# report of the simulate folder: the plot data are curve.csv's numbers (deflection in % of D)
"$stalk" report --in "$out/s" -q
for f in simulate_compression.png simulate_compression.svg simulate_compression_kinetic.png simulate_compression_breaks.png; do
  test -s "$out/s/plots/$f" || fail "report: plots/$f missing"
done
grep -q "Simulated compression test, seed 1" "$out/s/report.md" || fail "report.md lacks the simulate section"
/usr/bin/python3 - "$out/s/curve.csv" "$out/s/plots/simulate_compression.dat" <<'PY'
import sys
csv = [[float(v) for v in l.split(",")] for l in open(sys.argv[1]) if l[0].isdigit() or l[0] == "-"]
dat = [[float(v) for v in l.split()] for l in open(sys.argv[2]) if not l.startswith("#")]
assert len(csv) == len(dat) > 0, (len(csv), len(dat))
for c, p in zip(csv, dat):
    assert abs(p[0] - 100 * c[0]) <= 1e-9 * max(1.0, abs(p[0])) and p[1:4] == [c[1], c[2], c[4]] and p[4] == c[5], (c, p)
print("report plot data == curve.csv:", len(dat), "rows")
PY
# the break map: one point per line of breaks.csv, x in mm and the angle atan2(z, y) around the axis
/usr/bin/python3 - "$out/s/breaks.csv" "$out/s/plots/simulate_compression_breaks.dat" <<'PY'
import math, sys
modes = ["compression", "tension", "shear", "initial"]
brk = [l.rstrip("\n").split(",") for l in open(sys.argv[1]) if l[0].isdigit()]
dat = [[float(v) for v in l.split()] for l in open(sys.argv[2]) if not l.startswith("#")]
assert len(brk) == len(dat) > 0, (len(brk), len(dat))
for b, p in zip(brk, dat):
    x, y, z = (float(v) for v in b[4:7])
    assert abs(p[0] - 1e3 * x) <= 1e-9 and abs(p[1] - math.degrees(math.atan2(z, y))) <= 1e-6 and p[3] == modes.index(b[7]), (b, p)
print("break map == breaks.csv:", len(dat), "breaks")
PY

# convergence of one test and one seed, and its report
"$stalk" convergence --test compression --seeds 1 --out "$out/c" --threads 1 -q > "$out/conv.log"
/usr/bin/python3 - "$out/c/convergence.json" <<'PY'
import json, sys
c = json.load(open(sys.argv[1]))
assert [r["test"] for r in c["rows"]] == ["compression"] and c["seeds"] == [1], c["rows"]
r = c["rows"][0]
# the halved speed is half the speed
assert abs(r["halved"] - 0.5 * r["setting"]) <= 1e-12 * r["setting"], r
assert r["peak_or_work"] > 0 and r["peak_or_work_halved"] > 0
PY
"$stalk" report --in "$out/c" -q
/usr/bin/python3 - "$out/c/convergence.md" "$out/c/report.md" <<'PY'
import sys
table = [l for l in open(sys.argv[1]).read().splitlines() if l.startswith("|")]
report = open(sys.argv[2]).read()
assert any("compression" in l for l in table), table
assert all(l in report for l in table), "report.md lacks rows of convergence.md"
PY

# bad input: exit 2, the file, the field and the rule, no results folder
printf '{"material": {"bond": {"youngs_modulus_Pa": -1}}}' > "$out/bad.json"
set +e
"$stalk" simulate --test bending --config "$out/bad.json" --out "$out/x" 2> "$out/err1"; rc1=$?
"$stalk" report --in "$out/bad.json" 2> "$out/err2"; rc2=$?
# a folder that looks like a simulate folder but whose run.json lacks the results: exit 2, run.json named
mkdir "$out/y" && cp "$out/s/curve.csv" "$out/s/breaks.csv" "$out/y/" && printf '{"test": "compression"}' > "$out/y/run.json"
"$stalk" report --in "$out/y" 2> "$out/err3"; rc3=$?
# a simulate folder whose curve.csv has a row that is not numbers: exit 2, curve.csv and the line named
mkdir "$out/z" && cp "$out/s/run.json" "$out/s/breaks.csv" "$out/z/" && sed '5s/^[^,]*,/oops,/' "$out/s/curve.csv" > "$out/z/curve.csv"
"$stalk" report --in "$out/z" 2> "$out/err4"; rc4=$?
set -e
[ $rc1 -eq 2 ] && grep -q "bad.json: /material/bond/youngs_modulus_Pa must be > 0" "$out/err1" || fail "negative modulus: rc $rc1 $(cat "$out/err1")"
stray=$(ls -A "$out" | grep '^x' || true)
[ -z "$stray" ] || fail "a refused simulate left $stray behind"
[ $rc2 -eq 2 ] && grep -q "not a directory" "$out/err2" || fail "report of a file: rc $rc2 $(cat "$out/err2")"
[ $rc3 -eq 2 ] && grep -q "y/run.json: not a run.json of stalk simulate" "$out/err3" || fail "report of a bad run.json: rc $rc3 $(cat "$out/err3")"
[ $rc4 -eq 2 ] && grep -q "z/curve.csv' line 5" "$out/err4" || fail "report of a malformed curve.csv: rc $rc4 $(cat "$out/err4")"
[ ! -e "$out/z/report.md" ] || fail "a refused report wrote z/report.md"
echo "cli_simulate: all checks passed"
