#!/bin/bash
# saddle-params: defaults, overrides, content-stable rewrites, bad keys.
set -u
bin=${SADDLE_BIN:?}
tmp=$(mktemp -d "${SADDLE_TMP:-/tmp}/params.XXXXXX")
trap 'rm -rf "$tmp"' EXIT
pass=0 fail=0
ok() { if eval "$2"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $1"; fi; }

"$bin/saddle-params" - "$tmp/p"
ok "defaults: box 7 for the reference image" '[ "$(cat $tmp/p/smooth-reference.args)" = "--box 7" ]'
ok "defaults: crop distance 4" '[ "$(cat $tmp/p/crop.args)" = "--distance 4" ]'
ok "defaults: labels and side" '[ "$(cat $tmp/p/ingest.args)" = "--labels tz=1,mc1=2,mc2=3,mc3=4 --side right" ]'

touch -d '2000-01-01' "$tmp/p"/*.args
echo '{"side": "left", "labels": {"mc1": 7}, "surfaces": {"crop_sphere": [1, 2, 3, 9.5]}}' > "$tmp/s.json"
"$bin/saddle-params" --report "$tmp/r.json" "$tmp/s.json" "$tmp/p"
ok "override: crop sphere replaces the distance" '[ "$(cat $tmp/p/crop.args)" = "--sphere 1,2,3,9.5" ]'
ok "override: labels, side" '[ "$(cat $tmp/p/ingest.args)" = "--labels tz=1,mc1=7,mc2=3,mc3=4 --side left" ]'
ok "unchanged files keep their mtime" '[ "$(stat -c %Y $tmp/p/smooth-detail.args)" = "$(stat -c %Y $tmp/p/dilate.args)" ] && [ "$(date -d @$(stat -c %Y $tmp/p/dilate.args) +%Y)" = 2000 ]'
ok "changed files are rewritten" '[ "$(date -d @$(stat -c %Y $tmp/p/crop.args) +%Y)" != 2000 ]'
ok "report counts the changes" 'grep -q "\"changed\": 2" $tmp/r.json'

for v in '"auto"' -9.5; do
    echo "{\"model\": {\"mc1_attachment_shift\": $v}}" > "$tmp/m.json"
    "$bin/saddle-params" "$tmp/m.json" "$tmp/m"
    ok "model.mc1_attachment_shift $v reaches saddle-assemble" 'grep -q -- "--mc1-attachment-shift ${v//\"/}" $tmp/m/assemble.args'
done
for v in '"apex"' 3.25; do
    echo "{\"model\": {\"tz_attachment_shift\": $v}}" > "$tmp/m.json"
    "$bin/saddle-params" "$tmp/m.json" "$tmp/m"
    ok "model.tz_attachment_shift $v reaches saddle-assemble" 'grep -q -- "--tz-attachment-shift ${v//\"/}" $tmp/m/assemble.args'
done
echo '{"about": "no model keys"}' > "$tmp/m.json"
"$bin/saddle-params" "$tmp/m.json" "$tmp/m0"
ok "model: the attachment shifts default to apex and auto" 'grep -q -- "--tz-attachment-shift apex" $tmp/m0/assemble.args && grep -q -- "--mc1-attachment-shift auto" $tmp/m0/assemble.args'
echo '{"model": {"tz_attachment_shift": 0, "mc1_attachment_shift": 0}}' > "$tmp/m.json"
"$bin/saddle-params" "$tmp/m.json" "$tmp/m00"
ok "model: 0 and 0 give SPEC's table as printed" 'grep -q -- "--tz-attachment-shift 0" $tmp/m00/assemble.args && grep -q -- "--mc1-attachment-shift 0" $tmp/m00/assemble.args'
ok "the sample phantom's settings are a valid subject.json" '"$bin/saddle-params" "${SADDLE_SOURCE:-.}/data/subjects/phantom.json" "$tmp/ph" && grep -q -- "--mc1-attachment-shift auto" $tmp/ph/assemble.args && grep -q -- "--tz-attachment-shift apex" $tmp/ph/assemble.args'
ok "the real-anatomy sample's settings are a valid subject.json" '"$bin/saddle-params" "${SADDLE_SOURCE:-.}/data/subjects/opensim-hand.json" "$tmp/oh" && grep -q -- "--mc1-attachment-shift auto" $tmp/oh/assemble.args && grep -q -- "--tz-attachment-shift apex" $tmp/oh/assemble.args'

echo '{"frames": {"terms": "quartic", "window": "off", "complete": "mirror"}}' > "$tmp/fr.json"
"$bin/saddle-params" "$tmp/fr.json" "$tmp/fr"
ok "frames.terms, window, complete reach saddle-frame" '[ "$(cat $tmp/fr/frame.args)" = "--terms quartic --window off --complete mirror" ]'

for bad in '{"frames": {"complete": "both"}}' '{"surface": {}}' '{"surfaces": {"crop_distance": "4"}}' '{"surfaces": {"reference_box": 2.5}}' \
           '{"side": "up"}' '{"labels": {"mc4": 5}}' '{"surfaces": {"crop_box": [1, 2]}}' '[1]' '{' \
           '{"model": {"mc1_attachment_shift": "up"}}' '{"model": {"mc1_attachment_shift": 51}}' \
           '{"model": {"tz_attachment_shift": "auto"}}' '{"model": {"tz_attachment_shift": -60}}'; do
    echo "$bad" > "$tmp/bad.json"
    "$bin/saddle-params" "$tmp/bad.json" "$tmp/q" 2> "$tmp/err"
    rc=$?
    ok "bad subject.json $bad: exit 3 (got $rc)" '[ $rc -eq 3 ]'
    ok "bad subject.json $bad: one line naming the file" '[ $(wc -l < $tmp/err) -eq 1 ] && grep -q "^saddle-params: $tmp/bad.json: " $tmp/err'
done
ok "no parameter files written for a bad subject.json" '[ ! -e $tmp/q ] || [ -z "$(ls $tmp/q)" ]'
"$bin/saddle-params" 2>/dev/null; ok "usage error exits 2" '[ $? -eq 2 ]'

echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
