#!/usr/bin/env bash
# Issue 36's table: a checkpoint beside the ridge anchor fit on the checkpoint's own training clips,
# the rules oracle (noise floor) and a still face (l2_motion_still, l2_static), on the held-out real
# clips of both Bandai sets and on a fresh procedural world; the shipped default on the same clips.
#
#   bash scripts/evaluate_real_bodies.sh CKPT WORLDS OUT
#
# WORLDS holds the worlds of docs/synthetic_world.md ("Both Bandai sets"): bandai1/heldout,
# bandai2/heldout, W303 (b2f synth --clips 40 --seed 303) and W404 (--clips 160 --seed 404, the
# procedural anchor's fit). Writes OUT/{real1,real2,proc}.csv and the printed tables to OUT/tables.txt.
set -euo pipefail
ckpt=${1:?checkpoint}; worlds=${2:?folder of the worlds}; out=${3:?output folder}
b2f=${B2F:-.venv/bin/b2f}
default=${DEFAULT_CKPT:-b2f/data/default_b2f.pt}
mkdir -p "$out"
: > "$out/tables.txt"
for set in real1:bandai1/heldout real2:bandai2/heldout; do
  name=${set%%:*}; data=$worlds/${set#*:}
  # the anchor is fit on the checkpoint's training clips (its recorded data folders and split)
  echo "== $name: $data" | tee -a "$out/tables.txt"
  "$b2f" evaluate --ckpt "$ckpt" --data "$data" --split all --csv "$out/$name.csv" | tee -a "$out/tables.txt"
  "$b2f" evaluate --ckpt "$default" --data "$data" --split all --no-anchor --csv "$out/$name.default.csv" \
    | tee -a "$out/tables.txt"
done
echo "== proc: $worlds/W303 (anchor fit on W404)" | tee -a "$out/tables.txt"
"$b2f" evaluate --ckpt "$ckpt" --ckpt "$default" --data "$worlds/W303" --fit-data "$worlds/W404" --split all \
  --csv "$out/proc.csv" | tee -a "$out/tables.txt"
