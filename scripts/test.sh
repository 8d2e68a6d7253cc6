#!/usr/bin/env bash
# The test command of README.md: set-up, formatting, lints, and the whole suite on lavapipe
# with the validation layer on (every GPU test fails on any validation message), built with
# the `oidn` feature (Open Image Denoise from .tools/, see scripts/setup-debian.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
source scripts/oidn-env.sh
cargo fmt --all -- --check
# Both builds stay clean: the default one (no denoiser) and the one with Open Image Denoise,
# which the suite runs (tests/denoise.rs needs it).
cargo clippy --release --all-targets -- -D warnings
cargo clippy --release --all-targets --features oidn -- -D warnings
BUNDLEBAKE_VALIDATION=1 cargo test --release --features oidn
