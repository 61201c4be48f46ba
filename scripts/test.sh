#!/usr/bin/env bash
# The project's test command (README "Run the tests"): every unit, engine,
# command-line and multi-process test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace --all-targets "$@"
