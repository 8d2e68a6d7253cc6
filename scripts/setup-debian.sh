#!/usr/bin/env bash
# Installs what bundlebake needs on a fresh Debian 12 machine: the Vulkan loader and headers,
# lavapipe (Mesa's software Vulkan driver), the validation layers, and the system shaderc
# with the glslang/SPIRV-Tools archives it links against, and Debian's assimp test models
# (third-party glTF files the tests bake; see scenes/README.md). Uses sudo only when not root.
set -euo pipefail
packages=(mesa-vulkan-drivers libvulkan1 libvulkan-dev vulkan-validationlayers libshaderc-dev glslang-dev spirv-tools assimp-testmodels)
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
# shaderc-sys would fall back to a ~20-minute from-source build if this were missing.
test -f /usr/lib/x86_64-linux-gnu/libshaderc_combined.a || { echo "libshaderc_combined.a not found (libshaderc-dev)"; exit 1; }
command -v cargo >/dev/null || { echo "cargo not found: install a Rust toolchain (rustup)"; exit 1; }
