#!/usr/bin/env bash
# One side of a quadloop domain spread over two hosts, with its quadloop-bridge (docs/distributed.md).
# Run `controller` (or `workers`) on one machine and `plant` (or `tuner`) on the other; the
# bridges find each other only at the endpoints given (no discovery). `demo` runs both sides on
# this machine, in two network namespaces joined by a veth pair (root only).
set -euo pipefail

usage() {
  cat <<'EOF'
Usage: scripts/two-hosts.sh SIDE [options]

Sides:
  controller --listen tcp/ADDR:PORT     the controller and its bridge, accepting the plant's
  plant --controller tcp/HOST:PORT      plant, monitor and bridge; flies once the remote
                                        controller is up, prints the monitor's summary
  workers --listen tcp/ADDR:PORT [--count N]
                                        N `tuner worker` processes (default 2, at most 2 per
                                        host) and their bridge
  tuner --workers-at tcp/HOST:PORT [-- PSO ARGS]
                                        `tuner pso --attach` on the remote workers (and on any
                                        local ones); PSO ARGS go to `tuner pso`
  demo [--duration S]                   controller and plant sides on this machine, in two
                                        network namespaces over a veth pair (needs root)

Options:
  --domain NAME      this host's iceoryx2 domain (default: quadloop)
  --link NAME        the name both bridges share (default: quadloop); must match on both hosts
  --duration S       plant: fly S seconds instead of the scenario's duration
  --scenario NAME    plant and controller: the scenario (default: nominal); both sides must agree
  --out DIR          plant, controller: the launch's run directory (default: runs/<timestamp>)
  --zenoh-config F   a Zenoh JSON5 file for the bridge (TLS, access control)
  -h, --help         this help

Exit code: plant and controller are `quadloop launch --side ...` and exit with its codes (0 for
a clean flight, the monitor's verdict code otherwise, docs/reliability.md); the other sides 0
when their work completed, 2 for bad input, 1 when a process failed.
EOF
}

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${QUADLOOP_BIN_DIR:-$root/target/release}"
side="${1:-}"
[[ -n "$side" ]] || { usage >&2; exit 2; }
shift
domain=quadloop link=quadloop listen="" connect="" count=2 duration="" scenario=nominal out=""
zenoh_config="" pso_args=()

need() { [[ $# -ge 2 && -n "$2" ]] || { echo "two-hosts: $1 needs a value" >&2; exit 2; }; }
while [[ $# -gt 0 ]]; do
  case "$1" in
    --listen) need "$@"; listen="$2"; shift 2 ;;
    --controller|--workers-at) need "$@"; connect="$2"; shift 2 ;;
    --count) need "$@"; count="$2"; shift 2 ;;
    --domain) need "$@"; domain="$2"; shift 2 ;;
    --link) need "$@"; link="$2"; shift 2 ;;
    --duration) need "$@"; duration="$2"; shift 2 ;;
    --scenario) need "$@"; scenario="$2"; shift 2 ;;
    --out) need "$@"; out="$2"; shift 2 ;;
    --zenoh-config) need "$@"; zenoh_config="$2"; shift 2 ;;
    --) shift; pso_args=("$@"); break ;;
    -h|--help) usage; exit 0 ;;
    *) echo "two-hosts: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
done
[[ "$count" =~ ^[12]$ ]] || { echo "two-hosts: --count must be 1 or 2, got '$count'" >&2; exit 2; }
for b in plant controller monitor tuner quadloop-bridge quadloop; do
  [[ -x "$bin/$b" ]] || { echo "two-hosts: $bin/$b is missing: cargo build --release --workspace" >&2; exit 2; }
done

# The loop's two sides are `quadloop launch --side ...`: it supervises the bridge with the other
# processes (and starts it again should it die), judges the flight and cleans the domain.
launch_side() {
  local args=(launch --runs "$root/runs" --side "$1" --domain "$domain" --link "$link"
    --scenario "$scenario")
  [[ -n "$listen" ]] && args+=(--listen "$listen")
  [[ -n "$connect" ]] && args+=(--connect "$connect")
  [[ -n "$zenoh_config" ]] && args+=(--zenoh-config "$zenoh_config")
  [[ -n "$duration" ]] && args+=(--duration "$duration")
  [[ -n "$out" ]] && args+=(--out "$out")
  exec "$bin/quadloop" "${args[@]}"
}
case "$side" in
  controller)
    [[ -n "$listen" ]] || { echo "two-hosts: controller needs --listen tcp/ADDR:PORT" >&2; exit 2; }
    launch_side controller ;;
  plant)
    [[ -n "$connect" ]] || { echo "two-hosts: plant needs --controller tcp/HOST:PORT" >&2; exit 2; }
    launch_side plant ;;
esac

pids=()
cleanup() {
  local pid
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  for pid in "${pids[@]}"; do wait "$pid" 2>/dev/null || true; done
  pids=()
}
trap cleanup EXIT
trap 'exit 1' INT TERM

bridge_log="$(mktemp "${TMPDIR:-/tmp}/quadloop-bridge.XXXXXX")"
trap 'cleanup; rm -f "$bridge_log"' EXIT
bridge() {
  local args=(--side "$1" --domain "$domain" --link "$link")
  [[ -n "$listen" ]] && args+=(--listen "$listen")
  [[ -n "$connect" ]] && args+=(--connect "$connect")
  [[ -n "$zenoh_config" ]] && args+=(--zenoh-config "$zenoh_config")
  "$bin/quadloop-bridge" "${args[@]}" 2> >(tee -a "$bridge_log" >&2) &
  pids+=($!)
}

case "$side" in
  workers)
    [[ -n "$listen" ]] || { echo "two-hosts: workers needs --listen tcp/ADDR:PORT" >&2; exit 2; }
    bridge workers
    for ((id = 0; id < count; id++)); do
      "$bin/tuner" worker --domain "$domain" --id "$id" &
      pids+=($!)
    done
    echo "two-hosts: ${count} workers on '$domain'; Ctrl-C ends them" >&2
    wait "${pids[0]}"
    ;;
  tuner)
    [[ -n "$connect" ]] || { echo "two-hosts: tuner needs --workers-at tcp/HOST:PORT" >&2; exit 2; }
    bridge tuner
    # The remote workers show up here as proxy nodes `worker-<id>`; `--attach` needs them up.
    # The bridge says so when it opens a proxy; wait for that, for at most 30 s.
    for ((i = 0; i < 300; i++)); do
      grep -q "is on the other host" "$bridge_log" && break
      sleep 0.1
    done
    grep -q "is on the other host" "$bridge_log" || { echo "two-hosts: no remote worker after 30 s" >&2; exit 1; }
    "$bin/tuner" pso --attach --domain "$domain" "${pso_args[@]}"
    ;;
  demo)
    [[ $EUID -eq 0 ]] || { echo "two-hosts: demo needs root (ip netns)" >&2; exit 2; }
    a="qldemo$$a" b="qldemo$$b"
    remove_namespaces() {
      cleanup
      rm -f "$bridge_log"
      ip netns del "$a" 2>/dev/null || true
      ip netns del "$b" 2>/dev/null || true
    }
    trap remove_namespaces EXIT
    ip netns add "$a"
    ip netns add "$b"
    ip link add "qv$$a" netns "$a" type veth peer name "qv$$b" netns "$b"
    ip -n "$a" addr add 10.77.0.1/30 dev "qv$$a"
    ip -n "$b" addr add 10.77.0.2/30 dev "qv$$b"
    for n in "$a" "$b"; do ip -n "$n" link set lo up; done
    ip -n "$a" link set "qv$$a" up
    ip -n "$b" link set "qv$$b" up
    # Two domains: the namespaces share /dev/shm, so only the link may join the two sides.
    extra=()
    [[ -n "$duration" ]] && extra+=(--duration "$duration")
    ip netns exec "$b" "$0" controller --domain "${domain}-b" --link "$link" \
      --listen tcp/10.77.0.2:7447 --scenario "$scenario" &
    pids+=($!)
    ip netns exec "$a" "$0" plant --domain "${domain}-a" --link "$link" \
      --controller tcp/10.77.0.2:7447 --scenario "$scenario" ${out:+--out "$out"} "${extra[@]}"
    wait "${pids[0]}"
    ;;
  *) echo "two-hosts: unknown side '$side' (see --help)" >&2; exit 2 ;;
esac
