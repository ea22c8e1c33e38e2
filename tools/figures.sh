#!/bin/sh
# Regenerate docs/figures/ with the README's commands (every figure through the RTL in lockstep, the commands'
# defaults: seed 1, tungsten preset, the realistic `et` detector, the refined estimator).
#
#   sh tools/figures.sh            all figures
#   sh tools/figures.sh track crlb only these
#
# Each command writes into its own folder under build/figures/<name>/ (its CSVs and JSON stay there: the
# summary of the run is build/figures/<name>/summary.json); the PNG and SVG named in the README are copied to
# docs/figures/. A failing command stops the script with its exit status (nothing half-copied: files are
# copied only after the command succeeded).
set -eu
cd "$(dirname "$0")/.."

SCANGEN=target/release/scangen
cargo build --release -p scangen >&2

# name | scangen arguments | files copied to docs/figures
figures() {
    cat <<'LIST'
square|square --init truth|square
track|track|track
crlb|crlb|crlb
errmap|errmap|errmap
rotate|rotate|rotate
acquire|acquire|acquire_fine
LIST
}

want="$*"
mkdir -p docs/figures build/figures
figures | while IFS='|' read -r name args files; do
    if [ -n "$want" ]; then
        case " $want " in *" $name "*) ;; *) continue ;; esac
    fi
    out="build/figures/$name"
    echo "figures: scangen $args  (-> $out)" >&2
    # shellcheck disable=SC2086 # args is a word list on purpose
    "$SCANGEN" $args --quiet --json --out "$out" --force > "$out.json.tmp" || {
        rc=$?
        echo "figures: 'scangen $args' failed with exit status $rc" >&2
        exit $rc
    }
    mv "$out.json.tmp" "$out/summary.json"
    for f in $files; do
        cp "$out/$f.png" "$out/$f.svg" docs/figures/
    done
done
echo "figures: docs/figures/ updated" >&2
