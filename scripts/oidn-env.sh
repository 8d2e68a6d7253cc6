# Sourced by scripts/test.sh and scripts/demo.sh after scripts/setup-debian.sh: where the
# `oidn` cargo feature finds Open Image Denoise (the libraries unpacked into .tools/).
# OIDN_DIR is read by the `oidn` crate's build script (link search) and by ours (the
# binaries' run-time search path, so they run without LD_LIBRARY_PATH).
export OIDN_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/.tools/oidn-2.5.1.0/pyoidn/oidn"
