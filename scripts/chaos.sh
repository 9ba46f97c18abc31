#!/usr/bin/env bash
# Fault injection from the command line: real-time flights (and PSO runs for workers) in which a
# process is killed (or frozen) at a random moment and restarted, or whole launches disturbed
# from outside (a second launch, the launcher or the tuner killed, a neighbour domain, a forger),
# each trial on its own iceoryx2 domain. Prints a table per fault and `recovered: K/N` (or
# `refused: K/N`); writes chaos.md and chaos.json.
#
#   scripts/chaos.sh --trials 20 --process controller
#   scripts/chaos.sh --trials 10 --process random --signal STOP --faults 5
#   scripts/chaos.sh --trials 20 --process plant --signal STOP --hold-ms 1000
#   scripts/chaos.sh --trials 20 --process double-launch --duration 5
#
# All options are quadloop-chaos's (see --help). Exit code: 0 when every trial recovered (or was
# refused), 1 when one did not (its failed checks are printed), 2 for bad input.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/setup.sh"
# QUADLOOP_BIN_DIR points at binaries built already; otherwise build them all (the trials start
# plant, controller, monitor and tuner).
if [[ -n "${QUADLOOP_BIN_DIR:-}" ]]; then
  bin="$QUADLOOP_BIN_DIR"
else
  (cd "$root" && cargo build --release --quiet --workspace)
  bin="$root/target/release"
fi
cd "$root"
exec "$bin/quadloop-chaos" "$@"
