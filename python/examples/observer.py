#!/usr/bin/env python3
"""A quadloop observer in Python: reads every state and command of a domain from off the loop's
path (polled, no listener, so the plant and controller spend no notification on it) and prints
one line per second and a count of what it received and lost at the end.

    python examples/observer.py --domain lab [--csv states.csv]

An observer is not the monitor: `plant --await-monitor` counts subscribers, so an observer that
is running when the plant starts can stand in for a missing monitor there (the launcher waits for
the node named `monitor` instead). It exits at the plant's END_OF_RUN, or after --timeout.
"""

import argparse
import signal
import sys
import time

from quadloop import Bus, BusError, CommandSample, StateSample, mode

POLL_S = 0.01
MODES = {mode.NORMAL: "normal", mode.FAILSAFE: "FAILSAFE", mode.HANDOVER: "handover"}


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--domain", default="quadloop")
    p.add_argument("--timeout", type=float, default=600.0, help="stop after this long, s")
    p.add_argument("--csv", help="write tick, sim time, position and mode of every state here")
    args = p.parse_args()
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    try:
        # Not `monitor`: the launcher waits for a node of that name before it starts the plant,
        # and would take this one for the monitor.
        bus = Bus(args.domain, "observer")
        states = bus.inbox(StateSample, every=True, listen=False)
        commands = bus.inbox(CommandSample, every=True, listen=False)
    except (BusError, ValueError) as e:
        print(f"observer.py: {e}", file=sys.stderr)
        return 2 if isinstance(e, ValueError) else 1
    out = open(args.csv, "w") if args.csv else None
    if out:
        out.write("tick,sim_time_s,x_m,y_m,z_m,mode\n")
    received = {"state": 0, "command": 0}
    lost = {"state": 0, "command": 0}
    next_seq = {}
    last = None
    next_print = time.monotonic()
    deadline = time.monotonic() + args.timeout
    ended = False
    while not stop and not ended and time.monotonic() < deadline:
        for topic, inbox in (("state", states), ("command", commands)):
            while (s := inbox.take()) is not None:
                h = s.header
                received[topic] += 1
                key = (topic, h.run_id) if topic == "state" else topic
                if key in next_seq and h.seq > next_seq[key]:
                    lost[topic] += h.seq - next_seq[key]
                next_seq[key] = h.seq + 1
                if topic == "state":
                    last = s
                    if out:
                        x, y, z = s.body.position_m
                        out.write(f"{h.tick},{h.sim_time_s},{x},{y},{z},{h.mode}\n")
                    ended |= s.is_end_of_run()
        if last is not None and time.monotonic() >= next_print:
            h, f = last.header, last.header.loop_figures
            x, y, z = last.body.position_m
            print(
                f"t {h.sim_time_s:6.2f} s  pos ({x:6.3f}, {y:6.3f}, {z:6.3f}) m  "
                f"{MODES.get(h.mode, h.mode)}  round trip {f.round_trip_ns / 1e3:6.1f} µs  "
                f"misses {f.deadline_misses}",
                flush=True,
            )
            next_print += 1.0
        time.sleep(POLL_S)
    if out:
        out.close()
    print(
        f"observer.py: received {received['state']} states, {received['command']} commands; "
        f"lost {lost['state']} states, {lost['command']} commands"
        + ("" if ended else " (no END_OF_RUN seen)"),
        file=sys.stderr,
    )
    return 0 if ended else 1


if __name__ == "__main__":
    sys.exit(main())
