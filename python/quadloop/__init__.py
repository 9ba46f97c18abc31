"""quadloop's bus from Python, on iceoryx2's Python bindings.

- `quadloop.payload`: the samples (`StateSample`, `CommandSample`, ...) as ctypes structures with
  the Rust layouts and type names; needs no iceoryx2.
- `quadloop.bus`: `Domain` (prefix `ql_<domain>.`, service names `<domain>/<topic>`), `Bus` (a
  node), `Outbox` and `Inbox` with the settings every quadloop process uses, and the node names
  the watchers look for.
- `quadloop.layout`: the layouts as data, and the check against the Rust ones.
- `quadloop.pid`: a port of the PID baseline and the paper's helix, for the controller example.

`docs/bus.md` is the contract; `python/README.md` shows how to use this.
"""

from .payload import (
    SCHEMA_VERSION,
    CandidateSample,
    CommandBody,
    CommandHeader,
    CommandSample,
    EpisodeSample,
    FitnessSample,
    GainsSample,
    JobSample,
    LoopFigures,
    StateBody,
    StateHeader,
    StateSample,
    command_flags,
    loop_flags,
    mode,
    state_flags,
)

try:
    from .bus import (
        CONTROLLER,
        MONITOR,
        PLANT,
        Bus,
        BusError,
        Domain,
        Inbox,
        Outbox,
        event_id,
    )
except ImportError as _e:  # iceoryx2 is not installed: the layouts still are usable
    _missing = _e

    def __getattr__(name):
        raise ImportError(f"quadloop.{name} needs iceoryx2 (pip install 'iceoryx2==0.10.*')") from _missing
