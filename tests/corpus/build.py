"""Build the regression corpus: one small damaged log per defect the fuzzer found.

Every file is made from the project's own sample log ``sample_logs/pid_300g_s1.bin``
(its definitions, parameters and first data messages) with one precise
change; none holds bytes of a real log.  ``cases.json`` says what each one
reproduces and what the reader must do with it.  Run from the project root::

    python tests/corpus/build.py

``tests/test_corpus.py`` checks that the files are what this script makes and
that each one keeps the reader's contract (logtool/io/__init__.py).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
BASE = ROOT / "sample_logs" / "pid_300g_s1.bin"
HEAD = b"\xa3\x95"
FMT_TYPE = 0x80
FMT = struct.Struct("<BB4s16s64s")
DEFS = {"FMT", "UNIT", "MULT", "FMTU", "PARM", "MSG", "MODE", "EV"}


def _messages(data: bytes):
    """(type id, bytes) of every message of a clean log, and type id -> name."""
    lengths, names, out, pos = {FMT_TYPE: 89}, {FMT_TYPE: "FMT"}, [], 0
    while pos + 3 <= len(data) and data[pos:pos + 2] == HEAD:
        t = data[pos + 2]
        n = lengths[t]
        m = data[pos:pos + n]
        if t == FMT_TYPE:
            ft, fl, name, _, _ = FMT.unpack(m[3:])
            lengths[ft] = fl
            names[ft] = name.rstrip(b"\0").decode()
        out.append((t, m))
        pos += n
    return out, names


def base(data_messages: int = 120):
    """The sample log's definitions (FMT, UNIT, MULT, FMTU, PARM, MSG, MODE, EV) and first data messages."""
    msgs, names = _messages(BASE.read_bytes())
    out, n_data = [], 0
    for t, m in msgs:
        if names[t] in DEFS:
            out.append((t, m))
        elif n_data < data_messages:
            out.append((t, m))
            n_data += 1
    return out, names


def fmt_record(ftype, length, name: bytes, fmt: bytes, cols: bytes) -> bytes:
    return HEAD + bytes([FMT_TYPE]) + FMT.pack(ftype, length, name, fmt, cols)


def _id(names, name):
    return next(t for t, n in names.items() if n == name)


def _fmt_index(msgs, type_id):
    return next(i for i, (t, m) in enumerate(msgs) if t == FMT_TYPE and m[3] == type_id)


def _join(msgs) -> bytes:
    return b"".join(m for _, m in msgs)


def _patch_fmt(msgs, names, type_name, **kw) -> None:
    i = _fmt_index(msgs, _id(names, type_name))
    ft, fl, nm, f, c = FMT.unpack(msgs[i][1][3:])
    vals = {"type": ft, "length": fl, "name": nm, "format": f, "columns": c, **kw}
    msgs[i] = (FMT_TYPE, fmt_record(vals["type"], vals["length"], vals["name"], vals["format"], vals["columns"]))


def _replace_type(msgs, names, name, new_fmt: bytes, new_cols: bytes, values) -> None:
    """Give type ``name`` another (valid) format and rewrite its messages with ``values(k)``."""
    t = _id(names, name)
    length = 3 + struct.calcsize("<" + "".join(_STRUCT[c] for c in new_fmt.decode()))
    _patch_fmt(msgs, names, name, format=new_fmt, columns=new_cols, length=length)
    k = 0
    for i, (tt, _m) in enumerate(msgs):
        if tt == t:
            body = struct.pack("<" + "".join(_STRUCT[c] for c in new_fmt.decode()), *values(k))
            msgs[i] = (t, HEAD + bytes([t]) + body)
            k += 1


_STRUCT = {"B": "B", "b": "b", "M": "b", "n": "4s", "N": "16s", "Z": "64s", "Q": "Q", "f": "f", "d": "d",
           "H": "H", "h": "h", "i": "i", "I": "I", "c": "h", "C": "H", "e": "i", "E": "I"}


def cases() -> dict:
    """File name -> (bytes, description, expectation)."""
    out = {}

    def case(fname, what, data, expect="read", warns=None, absent=(), present=(), check=None):
        out[fname] = (data, {"what": what, "expect": expect, "warns": warns, "absent": list(absent),
                             "present": list(present), "check": check})

    # cause 1: one name under two ids, the later id without messages (two firmwares joined)
    msgs, names = base()
    i = _fmt_index(msgs, _id(names, "MSG"))
    ft, fl, nm, f, c = FMT.unpack(msgs[i][1][3:])
    msgs.append((FMT_TYPE, fmt_record(201, fl, nm, f, c)))
    case("cause1_name_under_two_ids.bin", "MSG defined under a second id that has no messages", _join(msgs),
         present=["MSG", "BARO"], check="firmware")

    # cause 2: a column list longer than its format that repeats a name (QB with TimeUS,Id,Id)
    msgs, names = base()
    _patch_fmt(msgs, names, "EV", columns=b"TimeUS,Id,Id")
    case("cause2_excess_repeated_column.bin", "EV's FMT: format QB, columns TimeUS,Id,Id", _join(msgs),
         warns="EV left out", absent=["EV"], present=["BARO", "CTUN"])

    # cause 3: MODE without Mode/ModeNum; EV without an integer Id; a non-integer Rsn
    msgs, names = base()
    _replace_type(msgs, names, "MODE", b"QBB", b"TimeUS,Md,Rsn", lambda k: (2_000_000 + k, 4, 1))
    case("cause3a_mode_without_mode_field.bin", "MODE with columns TimeUS,Md,Rsn", _join(msgs),
         present=["MODE"], check="no_modes")
    msgs, names = base()
    _replace_type(msgs, names, "EV", b"Qn", b"TimeUS,Id", lambda k: (2_000_000 + k, b"ARM"))
    case("cause3b_ev_id_not_integer.bin", "EV whose Id is a 4-character string", _join(msgs),
         present=["EV"])
    msgs, names = base()
    _replace_type(msgs, names, "MODE", b"QMBf", b"TimeUS,Mode,ModeNum,Rsn",
                  lambda k: (2_000_000 + k, 4, 4, 2.5 if k == 0 else math.nan))
    case("cause3c_mode_reason_not_integer.bin", "MODE.Rsn a float 2.5, then NaN", _join(msgs),
         present=["MODE"])

    # cause 4: the time field named past the format's characters (never decoded)
    msgs, names = base()
    _patch_fmt(msgs, names, "EV", format=b"B", columns=b"Id,TimeUS", length=4)
    case("cause4_time_column_past_format.bin", "EV: format B, columns Id,TimeUS", _join(msgs),
         warns="EV left out", absent=["EV"], present=["BARO"])

    # cause 5: a time field with a string format character
    msgs, names = base()
    _replace_type(msgs, names, "EV", b"NB", b"TimeUS,Id", lambda k: (b"12345", 10))
    case("cause5_time_field_string.bin", "EV: TimeUS with format N", _join(msgs),
         warns="EV left out.*time field TimeUS", absent=["EV"], present=["BARO"])

    # cause 6: PARM.Value not numeric
    msgs, names = base()
    _replace_type(msgs, names, "PARM", b"QNNf", b"TimeUS,Name,Value,Default",
                  lambda k: (1000 + k, b"RCMAP_THROTTLE" if k == 0 else f"P{k}".encode(),
                             b"abc" if k == 0 else b"1.5", 0.0))
    case("cause6_parm_value_not_numeric.bin", "PARM.Value a string ('abc' for RCMAP_THROTTLE)", _join(msgs),
         warns="parameter value", present=["PARM"], check="params_finite")

    # cause 7: an id redefined with another length, messages under both definitions
    msgs, names = base()
    t = _id(names, "EV")
    at = next(i for i, (tt, _) in enumerate(msgs) if tt == t)
    msgs.insert(at + 1, (FMT_TYPE, fmt_record(t, 3 + 8 + 2, b"EV", b"QH", b"TimeUS,Id")))
    msgs.insert(at + 2, (t, HEAD + bytes([t]) + struct.pack("<QH", 3_000_000, 10)))
    case("cause7_id_redefined_other_length.bin", "EV redefined as QH (13 bytes) after a QB message",
         _join(msgs), warns="EV left out.*defined twice", absent=["EV"], present=["BARO"])

    # cause 8: RCMAP_THROTTLE inf (and NaN for another parameter)
    msgs, names = base()
    pt = _id(names, "PARM")
    for i, (tt, m) in enumerate(msgs):
        if tt == pt:
            name = m[11:27].rstrip(b"\0")
            if name == b"RCMAP_THROTTLE":
                msgs[i] = (pt, m[:27] + struct.pack("<f", math.inf) + m[31:])
    case("cause8_rcmap_throttle_inf.bin", "PARM RCMAP_THROTTLE = inf", _join(msgs),
         warns="parameter value", check="params_finite")

    # cause 9: FMT's own definition redefined with fewer columns, plus an FMTU for it
    msgs, names = base()
    fu = _id(names, "FMTU")
    msgs.append((FMT_TYPE, fmt_record(FMT_TYPE, 89, b"FMT", b"BBnN", b"Type,Length,Name,Format")))
    msgs.append((fu, HEAD + bytes([fu]) + struct.pack("<QB16s16s", 5_000_000, FMT_TYPE, b"--#--", b"-----")))
    case("cause9_fmt_redefined_with_fmtu.bin", "FMT redefined BBnN, and an FMTU for type 128", _join(msgs),
         present=["FMT", "BARO"])

    # promise: one invalid format character in one FMT, for a type with no messages: nothing lost
    msgs, names = base()
    msgs.append((FMT_TYPE, fmt_record(202, 3 + 8 + 4, b"XUNU", b"Qx", b"TimeUS,V")))
    case("promise_bad_char_unused_type.bin", "an FMT with format 'Qx' for a type without messages",
         _join(msgs), present=["BARO", "CTUN", "PARM"])
    # ... and for a type that has messages: that type dropped, the rest read
    msgs, names = base()
    _patch_fmt(msgs, names, "BARO", format=b"QBfffcfIffx")
    case("promise_bad_char_used_type.bin", "BARO's format with an unknown character 'x'", _join(msgs),
         warns="BARO left out.*unknown character", absent=["BARO"], present=["CTUN", "PARM"])
    # one data message's type byte changed to FMT's
    msgs, names = base()
    i = next(i for i, (tt, _) in enumerate(msgs) if names.get(tt) == "CTUN")
    msgs[i] = (FMT_TYPE, msgs[i][1][:2] + bytes([FMT_TYPE]) + msgs[i][1][3:])
    case("promise_data_type_byte_fmt.bin", "one CTUN message's type byte set to 0x80", _join(msgs),
         present=["BARO", "CTUN"])
    # one bit flipped in FMT's own name
    msgs, names = base()
    m = bytearray(msgs[0][1])
    m[5] ^= 0x01
    msgs[0] = (FMT_TYPE, bytes(m))
    case("promise_fmt_name_bitflip.bin", "FMT's own FMT record with name 'GMT'", _join(msgs),
         present=["FMT", "BARO"])
    # a type named like an instance selection
    msgs, names = base()
    _patch_fmt(msgs, names, "RCOU", name=b"X[1]")
    case("promise_name_like_instance.bin", "RCOU's FMT renamed 'X[1]'", _join(msgs),
         warns="left out.*name", absent=["X[1]", "RCOU"], present=["BARO"])
    # non-ASCII name and columns
    msgs, names = base()
    _patch_fmt(msgs, names, "RFND", name=b"R\xc3\xa9N")
    _patch_fmt(msgs, names, "RCIN", columns=b"TimeUS,C\xff" + b",C" * 13)
    case("promise_non_ascii_fields.bin", "RFND named 'Ré', RCIN with a non-ASCII column", _join(msgs),
         warns="left out", absent=["RFND", "RCIN"], present=["BARO"])
    # NaN, inf and reversed times in data fields
    msgs, names = base()
    bt = _id(names, "BARO")
    k = 0
    for i, (tt, m) in enumerate(msgs):
        if tt == bt:
            b = bytearray(m)
            struct.pack_into("<f", b, 12, [math.nan, math.inf, -math.inf][k % 3])  # Alt
            struct.pack_into("<Q", b, 3, 10_000_000 - 1000 * k)  # reversed time
            msgs[i] = (bt, bytes(b))
            k += 1
    case("promise_nan_inf_reversed_time.bin", "BARO.Alt NaN/inf, BARO times running backwards", _join(msgs),
         present=["BARO"])
    # signalling NaNs (their float32 -> float64 cast raised numpy's "invalid value" warning)
    msgs, names = base()
    bt = _id(names, "BARO")
    for i, (tt, m) in enumerate(msgs):
        if tt == bt:
            msgs[i] = (bt, m[:12] + struct.pack("<I", 0x7F800001) + m[16:])  # Alt
    case("promise_signalling_nan.bin", "BARO.Alt a signalling NaN in every message", _join(msgs),
         present=["BARO"])
    # a log cut in the middle of an FMT
    msgs, names = base()
    data = _join(msgs)
    case("promise_cut_in_fmt.bin", "the sample log cut 40 bytes into its fourth FMT", data[:89 * 3 + 40],
         warns=r"cut off: the last message is 49 bytes short \(40 of its 89 bytes written\)", present=["FMT"])
    # one FMT, then bytes that are no messages: refused as a whole, in the log's terms
    case("promise_mostly_garbage.bin", "FMT's own FMT record, then 4000 bytes of 0xFF", data[:89] + b"\xff" * 4000,
         expect="refused", warns=None)
    # the text reader (pymavlink's DFReader_text) on damaged lines: read or refused, nothing else
    fmt_line = "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n"
    case("text_bad_format_char.log", "a text log whose BARO format has an unknown character",
         (fmt_line + "FMT, 130, 23, BARO, Qxf, TimeUS,Alt,Press\nBARO, 1000000, 10.0, 101325\n").encode(),
         expect="any")
    case("text_bad_values.log", "a text log with a string time stamp and a string altitude",
         (fmt_line + "FMT, 130, 23, BARO, Qff, TimeUS,Alt,Press\nBARO, abc, 10.0, 101325\n"
          "BARO, 2000000, zz, 101325\nFMT, 131, 23, MODE, QMB, TimeUS,Mode\nMODE, 1, x, 2\n").encode(),
         expect="any")
    case("text_garbage.log", "a text log: one FMT line, bytes that are not text, a cut FMT line",
         fmt_line.encode() + b"\xff\xfe garbage\nFMT, 130\n", expect="any")
    # a MULT of NaN and an FMTU naming more units than its type has columns
    msgs, names = base()
    mt = _id(names, "MULT")
    i = next(i for i, (tt, _) in enumerate(msgs) if tt == mt)
    msgs[i] = (mt, msgs[i][1][:-8] + struct.pack("<d", math.nan))
    fu = _id(names, "FMTU")
    msgs.append((fu, HEAD + bytes([fu]) + struct.pack("<QB16s16s", 5_000_000, _id(names, "EV"),
                                                       b"s#####", b"F-----")))
    case("promise_bad_units.bin", "a MULT of NaN; an FMTU for EV with 6 units for 2 columns", _join(msgs),
         warns="FMTU|MULT", present=["EV", "BARO"])
    # an FMTU marking MODE's Mode column (format 'M', which struct cannot size) as the instance
    msgs, names = base()
    fu = _id(names, "FMTU")
    msgs.append((fu, HEAD + bytes([fu]) + struct.pack("<QB16s16s", 5_000_000, _id(names, "MODE"),
                                                       b"s#--", b"F---")))
    case("promise_instance_not_integer.bin", "an FMTU naming MODE's 'M' column as its instance", _join(msgs),
         warns="not an integer", present=["MODE", "BARO"])
    return out


def main() -> None:
    manifest = {}
    for name, (data, desc) in cases().items():
        (HERE / name).write_bytes(data)
        manifest[name] = desc
    (HERE / "cases.json").write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    print(f"{len(manifest)} reproducers in {HERE}")


if __name__ == "__main__":
    main()
