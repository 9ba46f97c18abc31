#!/usr/bin/env python3
"""A quadloop controller in Python: answers every state of `<domain>/state` with a command on
`<domain>/command`, flying the PID baseline (a port of `controller/src/pid.rs`) on the paper's
helix. Run it in place of the `controller` binary:

    python examples/controller.py --domain lab
    plant --domain lab            # and a monitor, or `quadloop launch` without its controller

It exits 0 at the plant's END_OF_RUN, 1 when the plant dies or never comes.
"""

import argparse
import gc
import signal
import sys
import time

from quadloop import (
    CONTROLLER,
    Bus,
    BusError,
    CommandSample,
    StateSample,
    command_flags,
    state_flags,
)
from quadloop.pid import Helix, Pid

# How long a silent state stream is waited for before looking at the stop flag again.
IDLE_CHECK_S = 0.1


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain", default="quadloop")
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=30.0,
        help="give up if no state arrives within this long, s",
    )
    p.add_argument("--radius-m", type=float, default=1.0)
    p.add_argument("--angular-rate-rad-s", type=float, default=1.0)
    p.add_argument("--climb-rate-m-s", type=float, default=1.0)
    args = p.parse_args()

    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    try:
        # The node must be named `controller`: the plant watches that name in iceoryx2's node
        # list and flies its failsafe within ~30 ms of its death, instead of after the 250 ms
        # command timeout; the monitor and the launcher look for it too.
        bus = Bus(args.domain, CONTROLLER)
        states = bus.inbox(StateSample)
        commands = bus.outbox(CommandSample)
    except (BusError, ValueError) as e:
        print(f"controller.py: {e}", file=sys.stderr)
        return 2 if isinstance(e, ValueError) else 1

    helix = Helix(args.radius_m, args.angular_rate_rad_s, args.climb_rate_m_s)
    pid = Pid()
    command = CommandSample()
    last = None  # (run_id, tick) of the last state answered
    last_seq = 0  # seq of the last state taken
    sent = 0
    # States never taken: a latest-value reader descheduled skips to the newest. With the
    # commands sent they account for every state the plant published (the tests check it).
    skipped = 0
    runs = 0
    compute_ns = []
    started = time.monotonic()
    # A collection pause of the cyclic garbage collector is a missed period; the loop makes no
    # reference cycles, so reference counting frees everything.
    gc.disable()
    try:
        while not stop:
            _, dead = states.wait(IDLE_CHECK_S)
            state = states.take_latest()
            if state is None:
                if dead:
                    print("controller.py: the plant died", file=sys.stderr)
                    return 1
                if last is None and time.monotonic() - started > args.ready_timeout:
                    print(
                        f"controller.py: no state on `{args.domain}/state` after "
                        f"{args.ready_timeout} s",
                        file=sys.stderr,
                    )
                    return 1
                continue
            h, b = state.header, state.body
            if last is not None and h.run_id == last[0] and h.tick <= last[1]:
                continue
            skipped += h.seq - (last_seq + 1 if last is not None and h.run_id == last[0] else 0)
            last_seq = h.seq
            if state.is_end_of_run():
                if h.flags & state_flags.SERVING:
                    last = (h.run_id, h.tick)
                    continue
                break
            flags = 0
            if last is None or last[0] != h.run_id:
                pid.reset()
                runs += 1
                flags |= command_flags.RESET
                since = 1
            else:
                since = h.tick - last[1]
            last = (h.run_id, h.tick)

            compute_start = time.monotonic_ns()
            reference = helix.at(h.sim_time_s)
            out = pid.update(
                b.position_m,
                b.velocity_m_s,
                b.attitude,
                b.body_rate_rad_s,
                reference,
                helix.yaw_rad,
                since * h.dt_s,
            )
            ch, cb = command.header, command.body
            ch.seq = sent
            ch.state_seq = h.seq
            ch.state_tick = h.tick
            ch.state_stamp_ns = h.publish_stamp_ns
            ch.run_id = h.run_id
            ch.gains_id = 0
            ch.flags = flags
            ch.published = sent & 0xFFFFFFFF
            # Python cannot count its heap allocations; 0 says "not measured".
            ch.heap_allocations = 0
            cb.u[:] = out.u
            cb.reference_position_m[:] = reference[0]
            cb.reference_yaw_rad = helix.yaw_rad
            cb.attitude_setpoint[:] = out.attitude_setpoint
            publish = time.monotonic_ns()
            ch.publish_stamp_ns = publish
            ch.compute_ns = publish - compute_start
            commands.send(command)
            sent += 1
            compute_ns.append(ch.compute_ns)
    finally:
        gc.enable()
    compute_ns.sort()
    if compute_ns:
        p50 = compute_ns[len(compute_ns) // 2] / 1e3
        p99 = compute_ns[min(len(compute_ns) - 1, int(len(compute_ns) * 0.99))] / 1e3
        print(
            f"controller.py: {sent} commands over {runs} run(s), {skipped} states skipped, "
            f"compute p50 {p50:.1f} µs p99 {p99:.1f} µs",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
