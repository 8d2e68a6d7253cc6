#!/usr/bin/env bash
# The demo command of README.md: bakes the bundled Cornell box into out/cornell_box/
# (cornell.exr light map, denoised by Open Image Denoise, cornell.png preview, manifest.json),
# then renders the scene with its light map through the glTF camera
# (out/cornell_box/render.png).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
source scripts/oidn-env.sh
cargo run --release --features oidn -- bake scenes/cornell_box.gltf -o out/cornell_box --directions 1024 --denoise oidn "$@"
cargo run --release --features oidn -- render scenes/cornell_box.gltf --lightmaps out/cornell_box -o out/cornell_box/render.png --size 960x720
