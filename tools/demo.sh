#!/usr/bin/env bash
# The embedded default: builds the `lookaround` binary and runs `lookaround demo` — the simulated robot and
# the daemon exploring one test scene over LCM on loopback. Arguments go to `lookaround demo`
# (try --help, --policy random, --steps 600). Output lands in demo-out/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
if [ "$(id -u)" = 0 ]; then
    # Loopback multicast where we may set it up; elsewhere the demo says so and uses the in-process carrier.
    "$root/tools/bootstrap.sh" --network
fi
cargo build --quiet -p lookaround
exec "$root/target/debug/lookaround" demo "$@"
