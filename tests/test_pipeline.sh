#!/bin/bash
# The Make DAG (SPEC §8): every stage goes through the RUN launch prefix, a
# second run does nothing, touching the detail volume reruns only the detail
# stages, changing one parameter reruns only the stages that read it, a
# single file can be built with what it needs, and deleted stage files are
# made again with everything after them.
set -u
src=${SADDLE_SOURCE:?} bin=${SADDLE_BIN:?}
tmp=$(mktemp -d "${SADDLE_TMP:-/tmp}/pipeline.XXXXXX")
trap '[ -n "${KEEP:-}" ] || rm -rf "$tmp"' EXIT
pass=0 fail=0
ok() { if eval "$2"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $1"; fi; }

# The launch prefix records each invocation, then runs it.
cat > "$tmp/launch" <<SH
#!/bin/sh
echo "\$*" >> "$tmp/launched"
exec "\$@"
SH
chmod +x "$tmp/launch"
pipe() { make --no-print-directory -C "$src" -f pipeline/Makefile BIN="$bin" SUBJECTS="$tmp/subjects" OUT="$tmp/out" RUN="$tmp/launch" "$@"; }
stages() { sed -e 's|^[^ ]*/plot-experiments .*|plot|' -e 's|^[^ ]*/saddle-\([a-z]*\) .*|\1|' "$tmp/launched" | sort | uniq -c | awk '{print $2 "=" $1}' | tr '\n' ' '; }
# The later stages every change upstream of the model reruns: assembly, equilibrium,
# the 20 experiments, 5 comparisons, tables, plots, summary.
downstream="assemble=1 compare=5 equilibrium=1 plot=1 simulate=20 summary=1 tabulate=1"
with() { echo "$* $downstream" | tr ' ' '\n' | sort | tr '\n' ' ' | sed 's/^ *//'; }

"$bin/saddle-phantom" --seed 3 "$tmp/subjects/p3" > /dev/null
echo '{"pose": {"runs": 5, "samples": 20000}}' > "$tmp/subjects/p3/subject.json"   # keep the test short
pipe all > "$tmp/log1" 2>&1 || { cat "$tmp/log1"; exit 1; }
echo "first run: $(stages)"
ok "all 72 stages ran through the launch prefix" '[ $(wc -l < $tmp/launched) -eq 72 ]'
ok "each stage kind ran the expected number of times" '[ "$(stages)" = "$(with correct=6 crop=2 dilate=2 frame=1 ingest=2 isosurface=6 laplace=6 pose=2 quality=8 slice=1 smooth=6)" ]'
ok "the detail image is smoothed with n = 3, the reference with n = 7" 'grep -q "saddle-smooth --label 2 --box 3 .*detail.nii.gz" $tmp/launched && grep -q "saddle-smooth --label 2 --box 7 .*reference.nii.gz" $tmp/launched'
ok "reference surfaces get 3 Laplacian iterations, detail 1" '[ $(grep -c "saddle-laplace --iterations 3 .*reference" $tmp/launched) -eq 4 ] && [ $(grep -c "saddle-laplace --iterations 1 .*detail" $tmp/launched) -eq 2 ]'
ok "pose options from subject.json reach saddle-pose" '[ $(grep -c "saddle-pose --samples 20000 --runs 5 --seed 1 " $tmp/launched) -eq 2 ]'
ok "cartilage patches and quality reports exist" '[ -s $tmp/out/p3/surfaces/detail/mc1-cartilage.ply ] && [ -s $tmp/out/p3/surfaces/reference/mc3.quality.json ]'
ok "a log and a wall time per stage" '[ $(ls $tmp/out/p3/logs/*.log | wc -l) -ge 72 ] && [ $(ls $tmp/out/p3/logs/*.time | wc -l) -eq 72 ]'
ok "the model, the equilibrium, every experiment's report and CSV, tables and plots" '[ -s $tmp/out/p3/model/model.json ] && [ -s $tmp/out/p3/equilibrium.json ] && [ $(ls $tmp/out/p3/experiments/*.compare.json | wc -l) -eq 5 ] && [ $(ls $tmp/out/p3/experiments/*.csv | wc -l) -eq 20 ] && [ -s $tmp/out/p3/tables/single-muscles.md ] && [ -s $tmp/out/p3/tables/rom.csv ] && [ -s $tmp/out/p3/plots/single-muscles.png ]'
"${SADDLE_PYTHON:-/usr/bin/python3}" - "$tmp/out/p3/summary.json" "$tmp/out/summary.csv" > "$tmp/sumcheck" 2>&1 <<'PY'
import csv, json, sys
s = json.load(open(sys.argv[1]))
row = next(csv.DictReader(open(sys.argv[2])))
# summary.csv: a wall-time column per stage (summary.json has every stage but its own, the
# summary, on the first run)
for stage, t in s["stage_wall_s"].items():
    assert abs(float(row["wall_s_" + stage]) - t) <= 1e-9 * max(1, t), stage
assert len(s["stage_wall_s"]) >= 71 and abs(float(row["wall_s_total"]) - sum(s["stage_wall_s"].values())) < 1e-6
assert s["subject"] == "p3"
assert set(s["surfaces"]) >= {"reference/tz", "reference/mc1", "reference/mc2", "reference/mc3", "detail/tz", "detail/mc1", "detail/tz-cartilage", "detail/mc1-cartilage"}
for b in ("tz", "mc1", "mc2", "mc3"):
    assert len(s["frames"][b]["origin"]) == 3 and len(s["frames"][b]["axes"]) == 3
assert s["frames"]["tz"]["r"] > 0
for b in ("tz", "mc1"):
    assert s["poses"][b]["sd_deg"] >= 0
for k in ("offset_mm", "offset_deg", "residual_force_N", "residual_moment_Nmm"):
    assert isinstance(s["equilibrium"][k], float), k
assert s["equilibrium"]["residual_force_N"] <= 1e-6 and s["equilibrium"]["residual_moment_Nmm"] <= 1e-6
assert len(s["experiments"]) == 20
for name, e in s["experiments"].items():
    assert set(e["final_deg"]) == {"flexion", "adduction", "pronation"} and e["sim_s"] > 0 and e["wall_s"] > 0, name
assert set(s["rom"]) >= {"flexion_extension_deg", "adduction_abduction_deg"}
assert s["stage_wall_s"]["simulate-flexion"] > 0 and s["stage_wall_s"]["assemble"] > 0
print("summary.json has every key")
PY
rc=$?
ok "summary.json carries every key of issue 7" '[ $rc -eq 0 ] || { cat $tmp/sumcheck; false; }'
ok "summary.json and summary.csv" '[ -s $tmp/out/p3/summary.json ] && [ $(wc -l < $tmp/out/summary.csv) -eq 2 ] && grep -q "^p3," $tmp/out/summary.csv'

: > "$tmp/launched"
pipe all > "$tmp/log2" 2>&1
ok "a second run runs nothing, and says so" '[ ! -s $tmp/launched ] && grep -q "nothing to run" $tmp/log2'
pipe status > "$tmp/status"
ok "status: every result done" '! grep -qv " done$" $tmp/status && [ $(wc -l < $tmp/status) -eq 18 ]'

touch "$tmp/subjects/p3/detail.nii.gz"
pipe status > "$tmp/status"
ok "status: the detail results are stale" '[ $(grep -c " stale$" $tmp/status) -eq 12 ] && ! grep -q "reference.* stale" $tmp/status'
pipe all > "$tmp/log3" 2>&1
echo "after touching detail.nii.gz: $(stages)"
ok "touching the detail volume reruns only detail stages (and the poses)" '! grep -qE "saddle-(ingest|smooth|isosurface|correct|laplace|frame) .*/reference|surfaces/reference/[a-z0-9]+\.quality\.json" $tmp/launched && [ $(wc -l < $tmp/launched) -eq 50 ]'

: > "$tmp/launched"
echo '{"pose": {"runs": 5, "samples": 20000}, "surfaces": {"crop_distance": 5}}' > "$tmp/subjects/p3/subject.json"
pipe all > "$tmp/log4" 2>&1
echo "after changing crop_distance: $(stages)"
ok "a new crop distance reruns crop, the patch quality and what uses the patches" '[ "$(stages)" = "$(with crop=2 quality=2 slice=1)" ]'
ok "the new crop distance reaches saddle-crop" '[ $(grep -c "saddle-crop --distance 5 " $tmp/launched) -eq 2 ]'

rm -rf "$tmp/out/p3/surfaces"
: > "$tmp/launched"
pipe "$tmp/out/p3/surfaces/detail/tz.ply" > "$tmp/log5" 2>&1
echo "building one file: $(stages)"
ok "one file builds with exactly what it needs" '[ "$(stages)" = "correct=1 isosurface=1 laplace=1 smooth=1 " ] && [ -s $tmp/out/p3/surfaces/detail/tz.ply ]'

# A subject with a corrupt volume fails with a clear message while -k completes the others.
mkdir -p "$tmp/subjects/bad"
cp "$tmp/subjects/p3/reference.nii.gz" "$tmp/subjects/bad/reference.nii.gz"
head -c 2000 "$tmp/subjects/p3/detail.nii.gz" > "$tmp/subjects/bad/detail.nii.gz"
cp "$tmp/subjects/p3/subject.json" "$tmp/subjects/bad/subject.json"
rm -rf "$tmp/out/p3/surfaces/detail"
: > "$tmp/launched"
pipe -k all > "$tmp/log6" 2>&1
rc=$?
ok "make -k with a corrupt subject fails overall" '[ $rc -ne 0 ]'
ok "deleted stage files are made again, and so is what follows them (p3's poses, model, experiments)" 'grep -q "saddle-pose .*/out/p3/" $tmp/launched && grep -q "saddle-assemble .*--subject p3 " $tmp/launched && [ $(grep -c "saddle-simulate .*/out/p3/" $tmp/launched) -eq 20 ]'
ok "the corrupt volume is named in one clear message" 'grep -q "^saddle-ingest: $tmp/subjects/bad/detail.nii.gz: " $tmp/log6'
ok "the other subject is completed" '[ -s $tmp/out/p3/surfaces/detail/mc1-cartilage.quality.json ] && [ -s $tmp/out/p3/poses/tz.json ]'
ok "the corrupt subject still gets its reference surfaces" '[ -s $tmp/out/bad/surfaces/reference/tz.ply ]'
ok "no output of the failed stage is left" '[ ! -e $tmp/out/bad/volumes/detail.nii.gz ] && [ -z "$(ls -a $tmp/out/bad/volumes | grep tmp-)" ]'
pipe status > "$tmp/status" 2>&1
ok "status names the failed stage" 'grep -q "^bad detail-ingest failed" $tmp/status'

# With no subject at all, make all first makes the sample phantom, with its settings.
make --no-print-directory -C "$src" -f pipeline/Makefile BIN="$bin" SUBJECTS="$tmp/empty" OUT="$tmp/out-samples" \
    SHARED="$tmp/no-shared" samples > "$tmp/log7" 2>&1
ok "samples: the phantom is made with data/subjects/phantom.json as its subject.json" \
   '[ -s $tmp/empty/phantom/truth.json ] && cmp -s $src/data/subjects/phantom.json $tmp/empty/phantom/subject.json'
ok "samples: no real-anatomy subject without ../shared" '[ ! -e $tmp/empty/opensim-hand ]'
shared=${SADDLE_SHARED:-$src/../shared}
if [ -d "$shared/data/opensim-hand" ]; then
    make --no-print-directory -C "$src" -f pipeline/Makefile BIN="$bin" SUBJECTS="$tmp/empty2" OUT="$tmp/out-samples2" \
        SHARED="$shared" samples > "$tmp/log8" 2>&1
    ok "samples: the real-anatomy subject is made with data/subjects/opensim-hand.json as its subject.json" \
       '[ -s $tmp/empty2/opensim-hand/truth.json ] && cmp -s $src/data/subjects/opensim-hand.json $tmp/empty2/opensim-hand/subject.json'
else
    echo "skip: ../shared/data/opensim-hand is absent (the real-anatomy sample)"
fi

echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
