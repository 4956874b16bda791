"""Write tests/data/eds/pypi-canopen-readings.json: what PyPI ``canopen`` reads from every EDS
file in tests/data/eds/ (the reference test_eds_world.py compares our reader with).

PyPI canopen is never installed into the venv (our package has the same name): this script
uses the copy bench/bench_sdo_compare.py installs with
``pip install --no-deps --target bench/.vendor/pypi-canopen canopen==2.4.1`` (it installs it
the first time).  Run it again when a file is added to tests/data/eds/:

    .venv/bin/python tests/canopen/make_eds_readings.py
"""
from __future__ import annotations

import glob
import importlib.util
import io
import json
import math
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
DATA = os.path.join(REPO, "tests", "data", "eds")
OUT = os.path.join(DATA, "pypi-canopen-readings.json")
NODE_ID = 5     # the node id the files are also read with ($NODEID binding)


def _bench():
    spec = importlib.util.spec_from_file_location("bench_sdo_compare", os.path.join(REPO, "bench", "bench_sdo_compare.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def jsonable(value):
    """JSON form shared with the test: bytes -> {"hex": ...}, floats that JSON cannot hold -> text."""
    if isinstance(value, (bytes, bytearray)):
        return {"hex": bytes(value).hex()}
    if isinstance(value, float) and (math.isnan(value) or math.isinf(value)):
        return {"float": repr(value)}
    if isinstance(value, bool):
        return int(value)
    return value


def _without_comments(path) -> io.StringIO:
    """The file without its [Comments] section (free text, no object data)."""
    out, skip = [], False
    with open(path, encoding="latin-1") as fh:
        for line in fh:
            if line.strip().startswith("["):
                skip = line.strip().lower() == "[comments]"
            if not skip:
                out.append(line)
    return io.StringIO("".join(out))


def read_with_pypi(pypi, path, node_id, notes):
    import_eds = sys.modules["pypi_canopen.objectdictionary.eds"].import_eds
    try:
        od = import_eds(path, node_id)
    except Exception as exc:
        # PyPI canopen 2.4.1 reads [Comments] keys case-sensitively (Line5 vs line5) and then
        # refuses the whole file; the comments hold no object data, so read it without them
        notes.add(f"PyPI canopen refused the file as it is ({type(exc).__name__}: {exc}); "
                  f"read without its [Comments] section")
        od = import_eds(_without_comments(path), node_id)
    out = {}
    for index in sorted(od.indices if hasattr(od, "indices") else od):
        obj = od[index]
        entries = [obj] if isinstance(obj, pypi.objectdictionary.ODVariable) else [obj[s] for s in obj.subindices]
        for var in entries:
            out[f"{var.index:04X}:{var.subindex:02X}"] = {
                "name": var.name, "data_type": var.data_type, "access": var.access_type,
                "default": jsonable(var.default), "value": jsonable(var.value),
                "min": jsonable(var.min), "max": jsonable(var.max), "pdo": bool(var.pdo_mappable),
                "unit": var.unit or "", "factor": var.factor, "relative": bool(var.relative),
                "value_descriptions": {str(k): v for k, v in sorted(var.value_descriptions.items())},
            }
    return out


def main() -> int:
    bench = _bench()
    bench.ensure_vendor(bench.PYPI_SPEC)
    pypi = bench.load_pypi_canopen()
    readings = {"library": bench.PYPI_SPEC, "node_id": NODE_ID, "files": {}}
    for path in sorted(glob.glob(os.path.join(DATA, "*.eds")) + glob.glob(os.path.join(DATA, "*.dcf"))):
        name = os.path.basename(path)
        notes: set[str] = set()
        readings["files"][name] = {"plain": read_with_pypi(pypi, path, None, notes),
                                   "node": read_with_pypi(pypi, path, NODE_ID, notes),
                                   "notes": sorted(notes)}
        print(f"{name}: {len(readings['files'][name]['plain'])} entries")
    with open(OUT, "w", encoding="utf-8") as fh:
        json.dump(readings, fh, indent=1, sort_keys=True)
        fh.write("\n")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
