#!/usr/bin/env bash
# The peer, side by side: Blender Cycles (CPU, the same cores) bakes the same light maps as
# bundlebake on the same atlas, against the CPU reference `bundlebake sweep` caches in
# SWEEP_DIR, then `bundlebake sweep` bakes its own grid there, so both sets of figures come
# from one session on one machine (README, "Against Blender Cycles").
#
#   scripts/cycles-peer.sh [SCENE] [SWEEP_DIR] [CYCLES_SAMPLES] [DIRECTIONS] [BUNDLE_RES]
#
# Defaults: the bundled Cornell box, out/peer, Cycles at 4,8,16,32,64 samples (x16 sub-pixels
# a texel, scripts/cycles-peer.py says why), bundlebake at 64,256,1024 directions at 256²
# bundles (what its default picks for the Cornell box). A missing reference is computed first (16,384 paths a texel:
# about 15 minutes on 2 cores). Installs Blender and NumPy (its glTF importer needs it) with
# apt, using sudo only when not root.
set -euo pipefail
cd "$(dirname "$0")/.."
scene=${1:-scenes/cornell_box.gltf}
sweep_dir=${2:-out/peer}
samples=${3:-4,8,16,32,64}
directions=${4:-64,256,1024}
resolution=${5:-256}
threads=$(nproc)
missing=()
for p in blender python3-numpy; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
scripts/setup-debian.sh
cargo build --release --quiet
bundlebake=target/release/bundlebake
if [ ! -f "$sweep_dir/reference.json" ]; then
  "$bundlebake" sweep "$scene" -o "$sweep_dir" --directions 64 --bundle-res "$resolution" --reference-samples 16384
fi
echo "Blender Cycles, $threads threads:"
blender -b -noaudio --factory-startup -P scripts/cycles-peer.py -- \
  "$scene" "$sweep_dir" "$sweep_dir/cycles" "$samples" "$threads" 4 2>&1 | grep '^cycles' || {
  echo "the Cycles bake failed; run scripts/cycles-peer.py by hand to see why"; exit 1; }
echo "bundlebake at ${resolution}² bundles:"
"$bundlebake" sweep "$scene" -o "$sweep_dir" --directions "$directions" --bundle-res "$resolution" --reference-samples 16384
sed -n '/^| bundle/,/^$/p' "$sweep_dir/sweep.md"
