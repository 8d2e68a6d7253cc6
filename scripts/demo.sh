#!/usr/bin/env bash
# The demo command of README.md: bakes the bundled Cornell box into out/cornell_box/
# (cornell.exr light map, cornell.png preview, manifest.json).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
cargo run --release -- bake scenes/cornell_box.gltf -o out/cornell_box --directions 1024 --bundle-res 512 "$@"
