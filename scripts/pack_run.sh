#!/usr/bin/env bash
# Copies a run folder without what training and evaluation never read (meshes,
# face labels, render images, the contact stage's per-object partial files), so
# that it fits a transfer to a GPU machine. The stage stamps and manifests stay,
# so objects / render / contact / ik remain `cached` there.
# Usage: bash scripts/pack_run.sh SRC DST     e.g. runs/gpu_full runs/gpu
set -euo pipefail
src=${1:?source run folder}; dst=${2:?destination run folder}
[ -d "$src/ik" ] || {
  echo "pack_run: $src has no ik/ stage; run the pipeline --until ik first" >&2; exit 1; }
[ ! -e "$dst" ] || { echo "pack_run: $dst exists; remove it first" >&2; exit 1; }
cp -a "$src" "$dst"
find "$dst/objects" \( -name mesh.ply -o -name face_part.npy \) -delete
find "$dst/renders" -mindepth 1 -maxdepth 1 -type d -exec rm -rf {} +
rm -rf "$dst/contact/objects" "$dst/contact/proposals"
du -sh "$src" "$dst"
