#!/usr/bin/env bash
# The whole test suite, Rust and Python, from a fresh machine: installs what it needs, then runs
# formatting and lint checks, every Rust test target, and the cross-language tests.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# Each step prints the minutes since the start, so a slow CI log says where its time went.
step() { printf '\n=== [%d min] %s\n' "$((SECONDS / 60))" "$*"; }

step "bootstrap"
"$root/tools/bootstrap.sh"
export PATH="$root/.venv/bin:$PATH"

step "cargo fmt --check"
cargo fmt --all --check
step "cargo clippy (all targets, warnings are errors)"
cargo clippy --workspace --all-targets --quiet -- -D warnings
step "ruff (lint and format)"
ruff check --quiet tools tests models drivers lcm_types
ruff format --check --quiet tools tests models drivers lcm_types
step "cargo build (all targets in one invocation so features unify: the binary the cross-process tests run, and every test)"
cargo build --workspace --all-targets
step "cargo test"
cargo test --workspace --all-targets
if [ -n "$(find tests models -name 'test_*.py' -print -quit 2>/dev/null)" ]; then
    step "pytest"
    python -m pytest -q --durations=12 tests models
fi
step "done"
