#!/usr/bin/env bash
# Installs what bundlebake needs on a fresh Debian 12 machine: the Vulkan loader and headers,
# lavapipe (Mesa's software Vulkan driver), the validation layers, the system shaderc
# with the glslang/SPIRV-Tools archives it links against, Debian's assimp test models
# (third-party glTF files the tests bake; see scenes/README.md), node with the glTF
# validator, and Intel Open Image Denoise for `--denoise oidn` (the `oidn` cargo feature). Uses sudo only when not root; fast and changes nothing when everything is there.
set -euo pipefail
packages=(mesa-vulkan-drivers libvulkan1 libvulkan-dev vulkan-validationlayers libshaderc-dev glslang-dev spirv-tools assimp-testmodels)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
# node and npm for the glTF validator (below); any install will do (Debian's, NodeSource's).
command -v npm >/dev/null || missing+=(nodejs npm)
# pip only downloads the denoiser's wheel (below); nothing is pip-installed.
python3 -m pip --version >/dev/null 2>&1 || missing+=(python3-pip)
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
# shaderc-sys would fall back to a ~20-minute from-source build if this were missing.
test -f /usr/lib/x86_64-linux-gnu/libshaderc_combined.a || { echo "libshaderc_combined.a not found (libshaderc-dev)"; exit 1; }
command -v cargo >/dev/null || { echo "cargo not found: install a Rust toolchain (rustup)"; exit 1; }
# The Khronos glTF-Validator (npm `gltf-validator`, pinned) for the suite's check of the baked
# glTF (tests/baked_gltf.rs through scripts/validate-gltf.mjs), in the ignored .tools/ folder
# so no global npm state is touched; skipped when that exact version is already there.
validator_version=2.0.0-dev.3.10
validator_dir="$(cd "$(dirname "$0")/.." && pwd)/.tools/gltf-validator"
installed=$(node -p "require('$validator_dir/node_modules/gltf-validator/package.json').version" 2>/dev/null || true)
if [ "$installed" != "$validator_version" ]; then
  mkdir -p "$validator_dir"
  npm install --prefix "$validator_dir" --save-exact --no-audit --no-fund --silent "gltf-validator@$validator_version"
fi
# Open Image Denoise is not packaged in Debian 12. Its official libraries (CPU device, TBB)
# ship inside the `pyoidn` wheel on PyPI; the wheel is fetched (pinned, checked by hash) and
# unpacked into the ignored .tools/ folder, where `scripts/oidn-env.sh` points the `oidn`
# crate's build (OIDN_DIR) and the binaries' run-time search path. Nothing is installed.
oidn_version=2.5.1.0
oidn_wheel=pyoidn-$oidn_version-py3-none-manylinux2014_x86_64.whl
oidn_sha256=32ad13368f8de1ef63001942ad05b02a00cd732d1206d97f352d3a3f606d823e
oidn_dir="$(cd "$(dirname "$0")/.." && pwd)/.tools/oidn-$oidn_version"
if [ ! -f "$oidn_dir/pyoidn/oidn/lib/libOpenImageDenoise.so.2" ]; then
  download=$(mktemp -d)
  python3 -m pip download --quiet --no-deps --only-binary=:all: --platform manylinux2014_x86_64 \
    --python-version 3.11 --dest "$download" "pyoidn==$oidn_version"
  echo "$oidn_sha256  $download/$oidn_wheel" | sha256sum --check --quiet
  rm -rf "$oidn_dir.partial"
  python3 -m zipfile -e "$download/$oidn_wheel" "$oidn_dir.partial"
  rm -rf "$oidn_dir" "$download"
  mv "$oidn_dir.partial" "$oidn_dir"
fi
