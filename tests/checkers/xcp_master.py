"""Drives an XCP slave with pyxcp (0.29.20) as the master: the independent
reader of what crates/amb-xcp serves, on Ethernet (UDP) or on CAN through
python-can's SocketCAN backend. The XCP is all pyxcp's (its Master, its
transports, its response parsers); this script only sequences the commands
and decodes the DAQ samples.

    xcp_master.py (--udp HOST:PORT | --can IFACE --cmd-id ID --resp-id ID [--fd])
        [--upload NAME=ADDR:TYPE ...] [--download NAME=ADDR:TYPE=VALUE ...]
        [--daq NAME=ADDR:TYPE ... --daq-event N [--daq-prescaler 1] [--daq-s 1.0]]
        [--vanish-after-s T] [--timeout-s 2] [--connect-retry-s 0]
        [--can-interface socketcan] [--verbose] [--next SESSION ARGS...]...

TYPE is one of u8 i8 u16 i16 u32 i32 u64 i64 f32 f64, little-endian. ADDR,
ID and integer VALUEs take 0x prefixes; a CAN ID with bit 31 set is an
extended (29-bit) identifier (pyxcp's convention). --timeout-s bounds each
command's response. --can-interface picks another python-can backend.

Steps, in order (pyxcp configured in memory, no config file): CONNECT;
GET_STATUS; GET_COMM_MODE_INFO; GET_ID type 1 (pyxcp UPLOADs the string if
the response does not carry it); SYNCH (expected answer ERR_CMD_SYNCH);
each --upload: SHORT_UPLOAD of TYPE's size at ADDR (a value longer than
MAX_CTO-1, e.g. an f64 on classic CAN: SET_MTA + UPLOAD if the slave offers
slave block mode, else SHORT_UPLOADs of the pieces); each --download:
SET_MTA + DOWNLOAD of the encoded value (longer than MAX_CTO-2: DOWNLOAD +
DOWNLOAD_NEXT if the slave offers master block mode, else several
DOWNLOADs), then the upload above of what the slave holds; with --daq:
GET_DAQ_PROCESSOR_INFO, FREE_DAQ, ALLOC_DAQ(1), ALLOC_ODT(MIN_DAQ, n),
ALLOC_ODT_ENTRY per ODT, SET_DAQ_PTR + WRITE_DAQ per entry,
SET_DAQ_LIST_MODE (timestamp on, event N, prescaler, priority 0),
START_STOP_DAQ_LIST(select), START_STOP_SYNCH(start selected), DTOs for
--daq-s s, START_STOP_SYNCH(stop all); DISCONNECT.

ODT layout: each entry, in argument order, into the first ODT with room
(first fit), a new ODT when none has. A DTO is at most MAX_DTO bytes: the
identification field (1 byte for absolute ODT numbers; 2, 3 or 4 for the
relative kinds, as the key byte of GET_DAQ_PROCESSOR_INFO says), in the
first ODT the 4-byte DAQ timestamp, then the entries. DTOs are received by a
pyxcp FrameAcquisitionPolicy (the `policy` of pyxcp's Master, which the
transport's listener feeds every frame) and decoded in receive order: a
sample is ODT 0..n-1 of the list in sequence, a row [timestamp_raw, values
in --daq order]; a sample with an ODT missing, short or out of sequence is
counted in "incomplete", not a row.

--next: the arguments after it are another session (all of them again:
transport, steps), run in the same process after the one before has
disconnected; one JSON line per session. (Python and pyxcp take tens of
seconds to start in the emulated guest.) --connect-retry-s T: repeat a
timed-out CONNECT for up to T s (a slave still starting).

--vanish-after-s T (in the last session only): T s after DAQ started (without --daq: after the
downloads), print the JSON gathered so far and leave at once with
os._exit(0): no stop, no DISCONNECT (the slave must survive that).

stdout: one JSON object per session, one per line
  {"connect": {"max_cto", "max_dto", "byte_order", "address_granularity",
               "protocol_layer_version", "transport_layer_version",
               "slave_block_mode", "optional_comm_mode", "resource": {...}},
   "status": {"session_status": {...}, "resource_protection_status": {...},
              "state_number", "session_configuration"},
   "comm_mode": {"comm_mode_optional": {...}, "max_bs", "min_st", "queue_size",
                 "xcp_driver_version_number"} | {"error", "code"},
   "id": "..." | null, "id_error": {"error", "code"} | null,
   "synch": "ERR_CMD_SYNCH" | another error's name | "OK",
   "uploads": {NAME: value | null}, "upload_errors": {NAME: {"error", "code"}},
   "downloads": [{"name", "ok", "error", "code", "mode": "single" | "block" |
                  "split" | null, "read_back", "read_back_error"}],
   "daq": {"event", "prescaler", "daq_list", "odts", "layout": [[NAME...]...],
           "first_pid", "identification_field", "header_bytes",
           "timestamp_bytes", "processor_info": {...}, "rows": [[ts, v...]...],
           "dtos", "incomplete", "out_of_sequence", "short_dtos", "ctr_gaps",
           "dto_pids_head", "received_s", "error", "code", "failed_at"} | null,
   "vanished": bool, "disconnected": bool}
"error"/"code" are an XCP error answer's name and code (ERR_OUT_OF_RANGE,
34); such answers are recorded, not fatal (in "daq", "failed_at" names the
refused command and the DAQ steps end there). "dtos": DTOs received;
"out_of_sequence": DTOs not the ODT expected next; "ctr_gaps": breaks in
the XCP-on-Ethernet CTR over all slave packets (null on CAN);
"dto_pids_head": the first 16 DTOs' PIDs in receive order; "received_s":
START to STOP. Non-finite floats are the strings "NaN", "inf", "-inf".
Exit 0 when it ran (the values are the caller's to judge), 1 with a message
on stderr on a timeout, an XCP error answer to CONNECT or GET_STATUS, or
any other error.
"""
import argparse
import contextlib
import json
import logging
import math
import os
import socket
import struct
import sys
import threading
import traceback
import time

from traitlets.config import Config

# python-can imports asammdf (for its MF4 logger) when it is installed,
# which costs seconds in the emulated guest; nothing here writes MF4.
sys.modules.setdefault("asammdf", None)

from pyxcp.config import CustomArgs, General, PyXCP, Transport
from pyxcp.master import Master
from pyxcp.transport.base import FrameAcquisitionPolicy, FrameCategory
from pyxcp.types import XcpError, XcpResponseError, XcpTimeoutError

TYPES = {
    "u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i",
    "u64": "Q", "i64": "q", "f32": "f", "f64": "d",
}
TS_BYTES = 4
HEADER_BYTES = {
    "IDF_ABS_ODT_NUMBER": 1,
    "IDF_REL_ODT_NUMBER_ABS_DAQ_LIST_NUMBER_BYTE": 2,
    "IDF_REL_ODT_NUMBER_ABS_DAQ_LIST_NUMBER_WORD": 3,
    "IDF_REL_ODT_NUMBER_ABS_DAQ_LIST_NUMBER_WORD_ALIGNED": 4,
}

_T0 = time.monotonic()
VERBOSE = False
REAL_STDOUT = sys.stdout


class CheckError(Exception):
    pass


class XcpStepError(Exception):
    """An XCP error answer to one step of the DAQ setup."""

    def __init__(self, step, err):
        super().__init__(step)
        self.step = step
        self.err = err


def log(msg):
    if VERBOSE:
        print(f"xcp_master: {time.monotonic() - _T0:7.3f} s {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------ arguments
def parse_int(s, what):
    try:
        return int(s, 0)
    except ValueError:
        raise CheckError(f"{what}: {s!r} is not an integer") from None


def parse_loc(spec, with_value=False):
    """NAME=ADDR:TYPE or NAME=ADDR:TYPE=VALUE."""
    name, sep, rest = spec.partition("=")
    if not sep or not name:
        raise CheckError(f"{spec!r}: expected NAME=ADDR:TYPE{'=VALUE' if with_value else ''}")
    value = None
    if with_value:
        rest, sep, value = rest.partition("=")
        if not sep:
            raise CheckError(f"{spec!r}: expected NAME=ADDR:TYPE=VALUE")
    addr, sep, typ = rest.partition(":")
    if not sep or typ not in TYPES:
        raise CheckError(f"{spec!r}: TYPE must be one of {' '.join(TYPES)}")
    loc = {"name": name, "addr": parse_int(addr, spec), "type": typ, "size": struct.calcsize(TYPES[typ])}
    if with_value:
        if typ.startswith("f"):
            try:
                loc["value"] = float(value)
            except ValueError:
                raise CheckError(f"{spec!r}: {value!r} is not a number") from None
        else:
            loc["value"] = parse_int(value, spec)
        loc["data"] = encode(typ, loc["value"])  # a value TYPE cannot hold: refused before CONNECT
    return loc


def encode(typ, value):
    try:
        return struct.pack("<" + TYPES[typ], value)
    except struct.error as e:
        raise CheckError(f"cannot encode {value!r} as {typ}: {e}") from None


def decode(typ, data):
    return struct.unpack("<" + TYPES[typ], bytes(data))[0]


# ------------------------------------------------------------------ JSON helpers
def snake(name):
    out = []
    for i, ch in enumerate(name):
        if ch.isupper() and i and (name[i - 1].islower() or (i + 1 < len(name) and name[i + 1].islower())) \
                and name[i - 1] != "_":
            out.append("_")
        out.append(ch.lower())
    return "".join(out)


def plain(obj):
    """A construct Container (pyxcp's parsed responses) as plain JSON-able data."""
    if isinstance(obj, dict):
        return {snake(k): plain(v) for k, v in obj.items() if not k.startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, bool):
        return obj
    if isinstance(obj, str):  # EnumIntegerString and friends
        return str(obj)
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj
    if isinstance(obj, (bytes, bytearray)):
        return bytes(obj).hex()
    return str(obj)


def finite(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return "NaN" if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite(v) for v in obj]
    return obj


def err_name(err):
    """(name, code) of a parsed pyxcp XcpError (a code pyxcp has no name for: "0xNN")."""
    code = getattr(err, "intvalue", None)
    if code is None:
        code = int(err)
        return f"0x{code:02X}", code
    return str(err), code


def xcp_err(exc):
    """(name, code) of pyxcp's XcpResponseError."""
    return err_name(exc.get_error_code())


def err_record(exc):
    name, code = xcp_err(exc)
    return {"error": name, "code": code}


# ------------------------------------------------------------------ pyxcp setup
class DtoPolicy(FrameAcquisitionPolicy):
    """pyxcp's frame-acquisition hook: the transport's listener thread calls
    feed() for every frame; DAQ frames (payload from the PID on) are kept in
    receive order, with the transport's counter."""

    def __init__(self):
        super().__init__(filtered_out=None)
        self.lock = threading.Lock()
        self.dtos = []  # (counter, payload)
        self.counters = []  # counters of every frame from the slave, in order
        self.collect = False

    def feed(self, frame_type, counter, timestamp, payload):
        if frame_type == FrameCategory.DAQ:
            with self.lock:
                self.counters.append(counter)
                if self.collect:
                    self.dtos.append((counter, bytes(payload)))
        elif frame_type in (FrameCategory.RESPONSE, FrameCategory.EVENT, FrameCategory.SERV):
            with self.lock:
                self.counters.append(counter)

    def finalize(self):
        pass

    def snapshot(self):
        with self.lock:
            return list(self.dtos), list(self.counters)


def make_config(a):
    """The pyxcp configuration, as a pyxcp_conf.py would set it (c.General.*,
    c.Transport.*, c.Transport.Eth.* / c.Transport.Can.*)."""
    c = Config()
    c.General.disable_error_handling = True  # raw XcpResponseError, no retries
    c.General.connect_retries = 0
    c.Transport.timeout = a.timeout_s
    c.Transport.create_daq_timestamps = True
    if a.udp:
        host, sep, port = a.udp.rpartition(":")
        host = host.strip("[]")
        if not sep or not host:
            raise CheckError(f"--udp {a.udp!r}: expected HOST:PORT")
        c.Transport.layer = "ETH"
        c.Transport.Eth.host = host
        c.Transport.Eth.port = parse_int(port, "--udp port")
        c.Transport.Eth.protocol = "UDP"
        c.Transport.Eth.ipv6 = ":" in host
        transport = "eth"
    else:
        if a.cmd_id is None or a.resp_id is None:
            raise CheckError("--can needs --cmd-id and --resp-id")
        c.Transport.layer = "CAN"
        c.Transport.Can.interface = a.can_interface
        c.Transport.Can.channel = a.can
        c.Transport.Can.can_id_master = parse_int(a.cmd_id, "--cmd-id")
        c.Transport.Can.can_id_slave = parse_int(a.resp_id, "--resp-id")
        c.Transport.Can.fd = bool(a.fd)
        transport = "can"
    app = PyXCP(config=c)
    # What PyXCP._read_configuration does after reading a file.
    app.general = General(config=app.config, parent=app)
    app.transport = Transport(parent=app)
    app.custom_args = CustomArgs(config=app.config, parent=app)
    return transport, app


# ------------------------------------------------------------------ steps
def connect_fields(r):
    return {
        "max_cto": int(r.maxCto),
        "max_dto": int(r.maxDto),
        "byte_order": str(r.commModeBasic.byteOrder),
        "address_granularity": str(r.commModeBasic.addressGranularity),
        "protocol_layer_version": int(r.protocolLayerVersion),
        "transport_layer_version": int(r.transportLayerVersion),
        "slave_block_mode": bool(r.commModeBasic.slaveBlockMode),
        "optional_comm_mode": bool(r.commModeBasic.optional),
        "resource": plain(r.resource),
    }


def upload(x, loc):
    """SHORT_UPLOAD of the value; one that does not fit a CTO (an f64 on classic
    CAN): SET_MTA + UPLOAD if the slave offers slave block mode, else
    SHORT_UPLOADs of the pieces."""
    per = x.slaveProperties.bytesPerElement or 1
    size, per_cto = loc["size"], x.slaveProperties.maxCto - 1
    if size <= per_cto:
        data = x.shortUpload(max(1, size // per), loc["addr"])
    elif x.slaveProperties.slaveBlockMode:
        x.setMta(loc["addr"])
        data = x.upload(size // per)
    else:
        data = b"".join(x.shortUpload(max(1, min(per_cto, size - off) // per), loc["addr"] + off)
                        for off in range(0, size, per_cto))
    if len(data) < size:
        raise CheckError(f"uploading {size} bytes at 0x{loc['addr']:X} returned {len(data)}")
    return decode(loc["type"], data[:size])


def download(x, loc):
    """SET_MTA + DOWNLOAD(s); returns the mode used."""
    data = loc["data"]
    per_cto = x.slaveProperties.maxCto - 2
    x.setMta(loc["addr"])
    if len(data) <= per_cto:
        x.download(data)
        return "single"
    if x.slaveProperties.get("masterBlockMode"):
        # DOWNLOAD with the whole block's length, then DOWNLOAD_NEXT(s); the
        # slave answers the last one (or refuses any: then a second answer
        # may follow, which must not be taken for the next command's).
        try:
            x.download(data[:per_cto], block_mode_length=len(data))
            off = per_cto
            while off < len(data):
                chunk = data[off: off + per_cto]
                x.downloadNext(chunk, len(data) - off, last=off + len(chunk) >= len(data))
                off += len(chunk)
        except XcpResponseError:
            time.sleep(0.1)
            with x.transport.resQueue_condition:
                x.transport.resQueue.clear()
            raise
        return "block"
    for off in range(0, len(data), per_cto):
        x.download(data[off: off + per_cto])
    return "split"


def layout_odts(entries, max_dto, header):
    """First fit, in argument order: each entry into the first ODT with room
    (ODT 0 also carries the timestamp), a new ODT when none has."""
    odts, room = [], []
    for e in entries:
        if e["size"] > max_dto - header:
            raise CheckError(f"--daq {e['name']}: {e['size']} bytes do not fit a DTO "
                             f"(MAX_DTO {max_dto}, {header}-byte identification field)")
        for k, r in enumerate(room):
            if e["size"] <= r:
                break
        else:
            k = len(odts)
            odts.append([])
            room.append(max_dto - header - (TS_BYTES if k == 0 else 0))
            if e["size"] > room[k]:  # ODT 0 has no room for it: ODT 1
                k = len(odts)
                odts.append([])
                room.append(max_dto - header)
        odts[k].append(e)
        room[k] -= e["size"]
    if odts and not odts[0]:
        raise CheckError(f"no --daq entry fits ODT 0 next to the identification field and the "
                         f"{TS_BYTES}-byte timestamp (MAX_DTO {max_dto}); give a smaller one first")
    return odts


def step(name, fn, *args, **kws):
    try:
        return fn(*args, **kws)
    except XcpResponseError as e:
        raise XcpStepError(name, e) from None


def setup_daq(x, a, entries, daq):
    info = step("GET_DAQ_PROCESSOR_INFO", x.getDaqProcessorInfo)
    daq["processor_info"] = plain(info)
    idf = str(info.daqKeyByte.Identification_Field)
    header = HEADER_BYTES.get(idf)
    if header is None:
        raise CheckError(f"unknown identification field type {idf!r}")
    daq["identification_field"] = idf
    daq["header_bytes"] = header
    daq["timestamp_bytes"] = TS_BYTES
    max_dto = x.slaveProperties.maxDto
    odts = layout_odts(entries, max_dto, header)
    daq["odts"] = len(odts)
    daq["layout"] = [[e["name"] for e in odt] for odt in odts]
    lst = int(info.minDaq)  # the first dynamic DAQ list
    daq["daq_list"] = lst
    log(f"DAQ key {idf}, MAX_DTO {max_dto}, {len(odts)} ODT(s), list {lst}")
    step("FREE_DAQ", x.freeDaq)
    step("ALLOC_DAQ", x.allocDaq, 1)
    step("ALLOC_ODT", x.allocOdt, lst, len(odts))
    for i, odt in enumerate(odts):
        step("ALLOC_ODT_ENTRY", x.allocOdtEntry, lst, i, len(odt))
    for i, odt in enumerate(odts):
        for j, e in enumerate(odt):
            step("SET_DAQ_PTR", x.setDaqPtr, lst, i, j)
            step("WRITE_DAQ", x.writeDaq, 0xFF, e["size"], 0, e["addr"])
    step("SET_DAQ_LIST_MODE", x.setDaqListMode, 0x10, lst, a.daq_event, a.daq_prescaler, 0)
    first = step("START_STOP_DAQ_LIST", x.startStopDaqList, 2, lst)
    daq["first_pid"] = int(first.firstPid)
    return odts, lst


def decode_dtos(dtos, odts, lst, first_pid, header, daq):
    """Samples (all ODTs of one list sample joined) from DTOs in receive order,
    as [timestamp, values in --daq order]."""
    n = len(odts)
    # ODT k's payload after the identification field: ([timestamp,] values).
    layouts = [struct.Struct("<" + ("I" if k == 0 else "") + "".join(TYPES[e["type"]] for e in odt))
               for k, odt in enumerate(odts)]
    slots = [([0] if k == 0 else []) + [e["index"] + 1 for e in odt] for k, odt in enumerate(odts)]
    width = 1 + sum(len(odt) for odt in odts)
    rows, incomplete, out_of_seq, short = [], 0, 0, 0
    cur = None  # the sample being joined: [ts, v...]
    nxt = 0  # the ODT it needs next
    broken = False  # later ODTs of a sample already counted incomplete
    for _, p in dtos:
        if header == 1:
            odt, dl = p[0] - first_pid, lst
        elif header == 2:
            odt, dl = p[0], p[1]
        elif header == 3:
            odt, dl = p[0], p[1] | (p[2] << 8)
        else:
            odt, dl = p[0], p[2] | (p[3] << 8)
        if dl != lst or not 0 <= odt < n:
            out_of_seq += 1
            continue
        if odt == 0:
            if cur is not None:
                incomplete += 1
            cur, nxt, broken = [None] * width, 0, False
        elif cur is None or odt != nxt:
            out_of_seq += 1
            if cur is not None or not broken:
                incomplete += 1
            cur, broken = None, True
            continue
        lay = layouts[odt]
        if len(p) < header + lay.size:
            short += 1
            incomplete += 1
            cur, broken = None, True
            continue
        for slot, v in zip(slots[odt], lay.unpack_from(p, header)):
            cur[slot] = v
        nxt = odt + 1
        if nxt == n:
            rows.append(cur)
            cur, nxt = None, 0
    if cur is not None:
        incomplete += 1
    daq.update(rows=rows, dtos=len(dtos), incomplete=incomplete, out_of_sequence=out_of_seq,
               short_dtos=short, dto_pids_head=[p[0] for _, p in dtos[:16]])


def ctr_gaps(counters):
    gaps = 0
    for prev, c in zip(counters, counters[1:]):
        if (prev + 1) & 0xFFFF != c:
            gaps += 1
    return gaps


def emit(out):
    REAL_STDOUT.write(json.dumps(finite(out), allow_nan=False))
    REAL_STDOUT.write("\n")
    REAL_STDOUT.flush()


def run(a):
    uploads = [parse_loc(s) for s in a.upload]
    downloads = [parse_loc(s, with_value=True) for s in a.download]
    entries = [parse_loc(s) for s in a.daq]
    for i, e in enumerate(entries):
        e["index"] = i
    if entries and a.daq_event is None:
        raise CheckError("--daq needs --daq-event")
    transport, app = make_config(a)
    policy = DtoPolicy()
    out = {"connect": None, "status": None, "comm_mode": None, "id": None, "id_error": None,
           "synch": None, "uploads": {}, "upload_errors": {}, "downloads": [], "daq": None,
           "vanished": False, "disconnected": False}

    def vanish(daq_state=None):
        if daq_state is not None:
            finish_daq(*daq_state)
        out["vanished"] = True
        log("vanishing (os._exit(0), no stop, no DISCONNECT)")
        emit(out)
        os._exit(0)

    def finish_daq(odts, lst, t_start, t_stop=None):
        dtos, counters = policy.snapshot()
        d = out["daq"]
        d["received_s"] = round((t_stop or time.monotonic()) - t_start, 3)
        decode_dtos(dtos, odts, lst, d["first_pid"], d["header_bytes"], d)
        d["ctr_gaps"] = ctr_gaps(counters) if transport == "eth" else None

    x = Master(transport, config=app, policy=policy)
    try:
        x.transport.connect()
        if transport == "eth":
            with contextlib.suppress(OSError):
                x.transport.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        else:
            # A slow reader (Python in an emulated guest) must not lose
            # DTOs to a full socket buffer: 8 MiB, past rmem_max as root.
            sock = getattr(getattr(x.transport.can_interface, "can_interface", None), "socket", None)
            for opt in (33, socket.SO_RCVBUF):  # 33: SO_RCVBUFFORCE
                with contextlib.suppress(OSError, AttributeError):
                    sock.setsockopt(socket.SOL_SOCKET, opt, 8 << 20)
                    break
            # python-can sets the id filter after the socket is bound, so
            # loop frames of that moment are queued, and pyxcp (no software
            # filter then) would take one whose first byte (an E2E CRC) is
            # 0xFE or 0xFF for the answer to CONNECT: drop them first.
            time.sleep(0.3)
            with x.transport.resQueue_condition:
                x.transport.resQueue.clear()
        log("CONNECT")
        until = time.monotonic() + a.connect_retry_s
        while True:
            try:
                out["connect"] = connect_fields(x.connect())
                break
            except XcpTimeoutError:
                if time.monotonic() >= until:
                    raise
                time.sleep(0.5)
        log("GET_STATUS")
        out["status"] = plain(x.getStatus())
        log("GET_COMM_MODE_INFO")
        try:
            out["comm_mode"] = plain(x.getCommModeInfo())
        except XcpResponseError as e:
            out["comm_mode"] = err_record(e)
        log("GET_ID 1")
        try:
            out["id"] = x.identifier(1)
        except XcpResponseError as e:
            out["id_error"] = err_record(e)
        log("SYNCH")
        res = x.synch()  # pyxcp hands back the ERR packet's code byte for SYNCH
        out["synch"] = "OK" if not res else err_name(XcpError.parse(bytes(res[:1])))[0]
        for u in uploads:
            log(f"SHORT_UPLOAD {u['name']}")
            try:
                out["uploads"][u["name"]] = upload(x, u)
            except XcpResponseError as e:
                out["uploads"][u["name"]] = None
                out["upload_errors"][u["name"]] = err_record(e)
        for d in downloads:
            log(f"DOWNLOAD {d['name']} = {d['value']!r}")
            rec = {"name": d["name"], "ok": True, "error": None, "code": None, "mode": None,
                   "read_back": None, "read_back_error": None}
            try:
                rec["mode"] = download(x, d)
            except XcpResponseError as e:
                rec["ok"] = False
                rec.update(err_record(e))
            try:
                rec["read_back"] = upload(x, d)
            except XcpResponseError as e:
                rec["read_back_error"] = err_record(e)
            out["downloads"].append(rec)
        if entries:
            daq = out["daq"] = {"event": a.daq_event, "prescaler": a.daq_prescaler, "daq_list": None,
                                "odts": None, "layout": None, "first_pid": None,
                                "identification_field": None, "header_bytes": None,
                                "timestamp_bytes": None, "processor_info": None, "rows": [],
                                "dtos": 0, "incomplete": 0, "out_of_sequence": 0, "short_dtos": 0,
                                "ctr_gaps": None, "dto_pids_head": [], "received_s": 0.0,
                                "error": None, "code": None, "failed_at": None}
            try:
                log("DAQ setup")
                odts, lst = setup_daq(x, a, entries, daq)
                policy.collect = True
                step("START_STOP_SYNCH(start)", x.startStopSynch, 1)
                t_start = time.monotonic()
                log("DAQ running")
                if a.vanish_after_s is not None:
                    time.sleep(max(0.0, t_start + a.vanish_after_s - time.monotonic()))
                    vanish((odts, lst, t_start))
                time.sleep(max(0.0, t_start + a.daq_s - time.monotonic()))
                step("START_STOP_SYNCH(stop)", x.startStopSynch, 0)
                log("DAQ stopped")
                t_stop = time.monotonic()
                time.sleep(0.05)  # DTOs still in flight
                policy.collect = False
                finish_daq(odts, lst, t_start, t_stop)
            except XcpStepError as e:
                policy.collect = False
                daq["failed_at"] = e.step
                daq.update(err_record(e.err))
        elif a.vanish_after_s is not None:
            time.sleep(a.vanish_after_s)
            vanish()
        log("DISCONNECT")
        try:
            x.disconnect()
            out["disconnected"] = True
        except XcpResponseError as e:
            out["disconnect_error"] = err_record(e)
    except XcpTimeoutError as e:
        raise CheckError(f"timeout: {str(e).splitlines()[0]}") from None
    finally:
        with contextlib.suppress(Exception):
            x.close()
    return out


def main():
    global VERBOSE
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--udp", metavar="HOST:PORT")
    g.add_argument("--can", metavar="IFACE")
    ap.add_argument("--cmd-id", metavar="ID")
    ap.add_argument("--resp-id", metavar="ID")
    ap.add_argument("--fd", action="store_true")
    ap.add_argument("--can-interface", default="socketcan",
                    help="python-can backend for --can (default socketcan)")
    ap.add_argument("--upload", action="append", default=[], metavar="NAME=ADDR:TYPE")
    ap.add_argument("--download", action="append", default=[], metavar="NAME=ADDR:TYPE=VALUE")
    ap.add_argument("--daq", action="append", default=[], metavar="NAME=ADDR:TYPE")
    ap.add_argument("--daq-event", type=int, metavar="N")
    ap.add_argument("--daq-prescaler", type=int, default=1)
    ap.add_argument("--daq-s", type=float, default=1.0)
    ap.add_argument("--vanish-after-s", type=float, metavar="T")
    ap.add_argument("--timeout-s", type=float, default=2.0)
    ap.add_argument("--connect-retry-s", type=float, default=0.0, metavar="T")
    ap.add_argument("--verbose", action="store_true", help="steps and pyxcp's log on stderr")
    groups, cur = [], []
    for w in sys.argv[1:]:
        if w == "--next":
            groups.append(cur)
            cur = []
        else:
            cur.append(w)
    groups.append(cur)
    sessions = [ap.parse_args(g) for g in groups]
    for a in sessions[:-1]:
        if a.vanish_after_s is not None:
            ap.error("--vanish-after-s ends the process: only in the last session")
    a = sessions[0]
    VERBOSE = a.verbose
    # pyxcp's log on stderr: warnings, with --verbose its INFO too (its DEBUG
    # prints every frame; PYXCP_DEBUG=1 in the environment turns that on).
    level = logging.DEBUG if os.environ.get("PYXCP_DEBUG") == "1" else logging.INFO if VERBOSE else logging.WARNING
    logging.basicConfig(stream=sys.stderr, level=level, format="%(name)s: %(levelname)s %(message)s")
    for i, a in enumerate(sessions):
        if i:
            # Late frames of the session before (answers, DTOs in flight)
            # must not meet the next session's new socket.
            time.sleep(0.5)
        try:
            # pyxcp (rich) may print; keep stdout for the JSON objects.
            with contextlib.redirect_stdout(sys.stderr):
                out = run(a)
        except CheckError as e:
            print(f"xcp_master: {e}", file=sys.stderr)
            return 1
        except XcpResponseError as e:
            name, code = xcp_err(e)
            print(f"xcp_master: XCP error {name} (0x{code:02X})", file=sys.stderr)
            traceback.print_exc(file=sys.stderr)
            return 1
        except Exception as e:  # noqa: BLE001 - any failure is the checker's exit 1
            print(f"xcp_master: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
        emit(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
