#!/usr/bin/env bash
# Reproduces the README's table-vs-analytic reflectance numbers (release build).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo run --release --quiet -- bench --only lut "$@"
