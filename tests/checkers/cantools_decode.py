"""Decodes CAN frames with cantools against a DBC: the independent reader
of what amb_signals::can puts on the wire (tests/tests/dbc_cantools.rs).

stdin: {"dbc": PATH, "frames": [{"id": N, "data": HEX}, ...]}
stdout: [{"name": MESSAGE, "signals": {NAME: VALUE, ...}}, ...]
"""
import json
import sys

import cantools

req = json.load(sys.stdin)
# strict: overlapping signals, signals past the frame and the like refuse the file
db = cantools.database.load_file(req["dbc"], strict=True)
out = []
for f in req["frames"]:
    msg = db.get_message_by_frame_id(f["id"])
    data = bytes.fromhex(f["data"])
    if len(data) != msg.length:
        raise SystemExit(f"{msg.name}: {len(data)} bytes on the wire, the DBC says {msg.length}")
    sig = msg.decode(data, decode_choices=False, scaling=True)
    out.append({"name": msg.name, "is_fd": bool(msg.is_fd), "signals": {k: float(v) for k, v in sig.items()}})
json.dump(out, sys.stdout)
