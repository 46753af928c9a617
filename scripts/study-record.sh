#!/bin/bash
# A study's record in the repository: the designs done (their result.json and their runs'
# summary.json, not the fields), so that a study longer than a machine's life goes on
# elsewhere. `valsalva study` skips a design with a result and reads its figures again off
# the summaries (and runs again a design whose runs are shorter than the study now asks).
#   scripts/study-record.sh save OUT RECORD      # OUT's designs done → RECORD/designs/
#   scripts/study-record.sh restore RECORD OUT   # RECORD's designs → OUT, then:
#   valsalva study cases/study/paper-36.toml --out OUT
# e.g. RECORD = docs/study/paper-36. `save` copies only designs with status "ok" and leaves
# the record's other designs as they are.
set -euo pipefail

usage() {
    sed -n '2,10p' "$0" >&2
    exit 2
}

[ $# -eq 3 ] || usage
case "$1" in
save)
    out=$2 record=$3
    [ -d "$out/designs" ] || { echo "study-record: no $out/designs" >&2; exit 1; }
    n=0
    for d in "$out"/designs/design-*/; do
        d=${d%/}
        name=$(basename "$d")
        [ -f "$d/result.json" ] || continue
        grep -q '"status": "ok"' "$d/result.json" || continue
        mkdir -p "$record/designs/$name"
        cp "$d/result.json" "$record/designs/$name/"
        for s in "$d"/*/summary.json; do
            [ -f "$s" ] || continue
            run=$(basename "$(dirname "$s")")
            mkdir -p "$record/designs/$name/$run"
            cp "$s" "$record/designs/$name/$run/"
        done
        n=$((n + 1))
    done
    # The plots are not kept: they are drawn again from the table (`valsalva study … --collect`).
    for f in study.csv study.json trends.json; do
        [ -f "$out/$f" ] && cp "$out/$f" "$record/"
    done
    echo "study-record: $n designs done saved to $record"
    ;;
restore)
    record=$2 out=$3
    [ -d "$record/designs" ] || { echo "study-record: no $record/designs" >&2; exit 1; }
    mkdir -p "$out/designs"
    n=0
    for d in "$record"/designs/design-*/; do
        d=${d%/}
        name=$(basename "$d")
        if [ -f "$out/designs/$name/result.json" ]; then
            continue
        fi
        mkdir -p "$out/designs/$name"
        cp -r "$d"/. "$out/designs/$name/"
        n=$((n + 1))
    done
    echo "study-record: $n designs restored to $out"
    ;;
*)
    usage
    ;;
esac
