"""Cross-checks Rust LCM encodings against the Python types the real lcm-gen generates.

Usage: check_encodings.py CASE_DIR (with the lcm-gen Python output on PYTHONPATH).

CASE_DIR holds, per example, NNN.type (the full type name), NNN.bin (the Rust encoding) and, for most,
NNN.json (the value in full). For each example this script checks that the Python decoder reads NNN.bin and
its encoder writes the same bytes back, and that the value built in Python from NNN.json encodes to the same
bytes; it writes that encoding to NNN.py.bin for the Rust side to decode. Exits non-zero on any mismatch.
"""

import importlib
import json
import pathlib
import sys

INTEGERS = {"int8_t", "int16_t", "int32_t", "int64_t", "byte"}
FLOATS = {"float", "double"}


def resolve(full_name):
    package, _, name = full_name.rpartition(".")
    module = importlib.import_module(f"{package}.{name}" if package else name)
    return getattr(module, name)


def convert(type_name, dims, value):
    if dims:
        if type_name == "byte" and len(dims) == 1:
            return bytes(value)
        return [convert(type_name, dims[1:], v) for v in value]
    if type_name in INTEGERS:
        return int(value)
    if type_name in FLOATS:
        return float(value)
    if type_name == "boolean":
        return bool(value)
    if type_name == "string":
        return str(value)
    return build(resolve(type_name), value)


def build(cls, value):
    msg = cls()
    for name, type_name, dims in zip(cls.__slots__, cls.__typenames__, cls.__dimensions__, strict=True):
        setattr(msg, name, convert(type_name, list(dims or []), value[name]))
    return msg


def main():
    case_dir = pathlib.Path(sys.argv[1])
    failures = []
    checked = 0
    for type_file in sorted(case_dir.glob("*.type")):
        stem = type_file.with_suffix("")
        cls = resolve(type_file.read_text().strip())
        rust = stem.with_suffix(".bin").read_bytes()
        again = cls.decode(rust).encode()
        if again != rust:
            failures.append(f"{stem.name} {cls.__name__}: Python decode+encode differs from Rust bytes")
        json_file = stem.with_suffix(".json")
        if json_file.exists():
            built = build(cls, json.loads(json_file.read_text())).encode()
            if built != rust:
                failures.append(f"{stem.name} {cls.__name__}: built in Python, encodes differently from Rust")
            stem.with_suffix(".py.bin").write_bytes(built)
        checked += 1
    for f in failures:
        print(f)
    print(f"checked {checked} examples, {len(failures)} mismatches")
    sys.exit(1 if failures or checked == 0 else 0)


if __name__ == "__main__":
    main()
