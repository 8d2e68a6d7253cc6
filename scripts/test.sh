#!/usr/bin/env bash
# The test command of README.md: set-up, formatting, lints, and the whole suite on lavapipe
# with the validation layer on (every GPU test fails on any validation message).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup-debian.sh
cargo fmt --all -- --check
cargo clippy --release --all-targets -- -D warnings
BUNDLEBAKE_VALIDATION=1 cargo test --release
