#!/usr/bin/env bash
# Flies a scenario through the real-time pipeline: monitor, controller and plant as separate
# processes on one iceoryx2 domain, under the Rust supervisor (`quadloop launch`, cli/). This
# script only checks the run-time packages, builds the binaries and hands over; every option is
# `quadloop launch`'s (see --help), and so are the exit codes.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

# The plots need fontconfig and a font; say what is missing instead of installing it each time.
missing=()
for p in libfontconfig1 fonts-dejavu-core; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [[ ${#missing[@]} -gt 0 ]]; then
  echo "launch: missing run-time packages: ${missing[*]}; install them with ./scripts/setup.sh" >&2
  exit 2
fi

# QUADLOOP_BIN_DIR points at binaries built already (the tests use theirs); otherwise build.
# A side of a flight over two hosts (--side plant|controller) needs the bridge, with Zenoh.
if [[ -z "${QUADLOOP_BIN_DIR:-}" ]]; then
  packages=(-p plant-node -p controller-node -p monitor-node -p quadloop)
  args=("$@")
  for ((i = 0; i < ${#args[@]}; i++)); do
    case "${args[i]}" in
      --side=plant|--side=controller) packages+=(-p bridge) ;;
      --side) [[ "${args[i + 1]:-}" == plant || "${args[i + 1]:-}" == controller ]] && packages+=(-p bridge) ;;
    esac
  done
  (cd "$root" && cargo build --release --quiet "${packages[@]}")
  export QUADLOOP_BIN_DIR="$root/target/release"
fi
exec "$QUADLOOP_BIN_DIR/quadloop" launch --runs "$root/runs" "$@"
