"""The payload layouts as data, and their comparison with the Rust ones.

    python -m quadloop.layout                 # prints this package's layouts as JSON
    python -m quadloop.layout --compare FILE  # exits 1, naming each difference, unless FILE
                                              # (written by the Rust test
                                              # tests/tests/python_layout.rs) holds the same

A layout is, per structure: size, alignment, iceoryx2 type name (payloads only), and per field
its name, offset, size and type (`u64`, `f64`, `[f64; 3]`, or a structure's name, spelled as
Rust's `std::any::type_name` ends).
"""

import argparse
import ctypes
import json
import sys

from . import payload

_SCALARS = {
    ctypes.c_uint8: "u8",
    ctypes.c_uint32: "u32",
    ctypes.c_uint64: "u64",
    ctypes.c_double: "f64",
}


def type_spelling(t):
    if t in _SCALARS:
        return _SCALARS[t]
    if issubclass(t, ctypes.Array):
        return f"[{type_spelling(t._type_)}; {t._length_}]"
    if issubclass(t, ctypes.Structure):
        return t.__name__
    raise TypeError(f"no Rust spelling for {t!r}")


def describe(structure):
    fields = []
    for name, t in structure._fields_:
        f = getattr(structure, name)
        fields.append(
            {"name": name, "offset": f.offset, "size": f.size, "type": type_spelling(t)}
        )
    type_name = structure.type_name() if hasattr(structure, "type_name") else None
    return {
        "size": ctypes.sizeof(structure),
        "align": ctypes.alignment(structure),
        "type_name": type_name,
        "fields": fields,
    }


def layouts():
    return {
        "schema_version": payload.SCHEMA_VERSION,
        "structures": {s.__name__: describe(s) for s in payload.STRUCTURES},
    }


def differences(ours, theirs):
    """What differs between two layout documents, as sentences (empty when equal)."""
    out = []
    if ours["schema_version"] != theirs["schema_version"]:
        out.append(
            f"schema version: Python {ours['schema_version']}, Rust {theirs['schema_version']}"
        )
    mine, rust = ours["structures"], theirs["structures"]
    for name in sorted(set(mine) | set(rust)):
        if name not in mine:
            out.append(f"{name}: in Rust, missing in Python")
            continue
        if name not in rust:
            out.append(f"{name}: in Python, missing in Rust")
            continue
        a, b = mine[name], rust[name]
        for key in ("size", "align", "type_name"):
            if a[key] != b[key]:
                out.append(f"{name}.{key}: Python {a[key]!r}, Rust {b[key]!r}")
        fa, fb = a["fields"], b["fields"]
        for i in range(max(len(fa), len(fb))):
            x = fa[i] if i < len(fa) else None
            y = fb[i] if i < len(fb) else None
            if x != y:
                out.append(f"{name} field {i}: Python {x}, Rust {y}")
    return out


def main():
    p = argparse.ArgumentParser(description="quadloop payload layouts")
    p.add_argument("--compare", metavar="FILE", help="the Rust layouts (JSON) to compare with")
    args = p.parse_args()
    ours = layouts()
    if args.compare is None:
        json.dump(ours, sys.stdout, indent=2)
        print()
        return 0
    with open(args.compare) as f:
        theirs = json.load(f)
    diff = differences(ours, theirs)
    for d in diff:
        print(f"layout mismatch: {d}", file=sys.stderr)
    if diff:
        return 1
    n = sum(len(s["fields"]) for s in ours["structures"].values())
    print(f"{len(ours['structures'])} structures, {n} fields: Python layouts equal Rust's")
    return 0


if __name__ == "__main__":
    sys.exit(main())
