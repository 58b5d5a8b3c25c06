"""Dumps an MDF 4 file as asammdf reads it: the independent reader of what
amb_mdf::Writer writes (crates/amb-mdf/tests/asammdf.rs).

usage: mdf_dump.py FILE

stdout: one JSON object:
  {"asammdf": VERSION, "version": "4.10", "program": ID_PROG,
   "comment": HD comment text, "start_time_ns": N,
   "groups": [{"name": CG acquisition name, "comment": ..., "cycles": N,
               "master_index": index of the master channel or null,
               "channels": [{"name", "unit", "comment",
                             "dtype": numpy dtype of the raw samples ("<i2"),
                             "bits": [raw samples as f64 bit patterns (u64)],
                             "time_bits": [the timestamps' f64 bit patterns],
                             "texts": [the value-to-text conversion of each
                                       sample, str] or null}]}]}

Bit patterns come from struct.pack('<d', float(sample)), so they compare
exactly with what was written (integers as the f64 of their value).
"""
import json
import struct
import sys

try:
    import asammdf
    from asammdf import MDF
except ImportError as e:
    sys.exit(f"mdf_dump.py: asammdf is not importable ({e}): run hil/install-deps")


def bits(values):
    return [struct.unpack("<Q", struct.pack("<d", float(v)))[0] for v in values]


def text(v):
    if isinstance(v, bytes):
        return v.decode("utf-8")
    return str(v)


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: mdf_dump.py FILE")
    mdf = MDF(sys.argv[1])
    try:
        out = {
            "asammdf": asammdf.__version__,
            "version": mdf.version,
            "program": mdf.identification.program_identification.decode("latin-1").rstrip(" \0"),
            "comment": mdf.header.description,
            "start_time_ns": int(mdf.header.abs_time),
            "groups": [],
        }
        for gi, grp in enumerate(mdf.groups):
            cg = grp.channel_group
            g = {
                "name": cg.acq_name,
                "comment": cg.comment,
                "cycles": int(cg.cycles_nr),
                "master_index": mdf.masters_db.get(gi),
                "channels": [],
            }
            for ci, ch in enumerate(grp.channels):
                raw = mdf.get(group=gi, index=ci, raw=True)
                c = {
                    "name": ch.name,
                    "unit": ch.unit,
                    "comment": ch.comment,
                    "dtype": raw.samples.dtype.str,
                    "bits": bits(raw.samples),
                    "time_bits": bits(raw.timestamps),
                    "texts": None,
                }
                if ch.conversion is not None:
                    phys = mdf.get(group=gi, index=ci, raw=False)
                    c["texts"] = [text(v) for v in phys.samples]
                g["channels"].append(c)
            out["groups"].append(g)
    finally:
        mdf.close()
    json.dump(out, sys.stdout)


main()
