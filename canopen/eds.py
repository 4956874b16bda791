"""EDS / DCF files (CiA 306, the INI format) to and from :class:`~canopen.od.ObjectDictionary`.

>>> od = load_eds("drive.eds")                 # doctest: +SKIP
>>> od.find("Statusword").index                # doctest: +SKIP
24641

Errors name the file, the line and the field (:class:`~canopen.errors.EdsError`).
"""
from __future__ import annotations

import copy
import datetime as _dt
import io
import logging
import os
import re

from . import datatypes as dt
from .errors import CanOpenError, EdsError
from .od import ARRAY, DOMAIN_OBJ, RECORD, VAR, ObjectDictionary, Record, Variable

_SECTION = re.compile(r"^\[(?P<name>[^\]]+)\]\s*$")
_OBJ = re.compile(r"^(?P<index>[0-9A-Fa-f]{4})$")
_SUB = re.compile(r"^(?P<index>[0-9A-Fa-f]{4})sub(?P<sub>[0-9A-Fa-f]{1,2})$", re.IGNORECASE)
_NODEID = re.compile(r"\$NODEID", re.IGNORECASE)

log = logging.getLogger(__name__)

_ACCESS = {"ro": "ro", "wo": "wo", "rw": "rw", "rwr": "rwr", "rww": "rww", "const": "const"}


class _Section:
    def __init__(self, name: str, line: int):
        self.name = name
        self.line = line
        self.keys: dict[str, tuple[str, int]] = {}   # lower-case key -> (value, line)
        self.names: dict[str, str] = {}                # lower-case key -> key as written

    def get(self, key: str, default=None):
        item = self.keys.get(key.lower())
        return default if item is None else item[0]

    def line_of(self, key: str) -> int:
        item = self.keys.get(key.lower())
        return self.line if item is None else item[1]


class _Reader:
    """One file being read: its source name and the warnings about it."""

    def __init__(self, source: str):
        self.source = source
        self.warnings: list[str] = []

    def warn(self, line: int | None, message: str) -> None:
        where = f"{self.source} line {line}" if line else self.source
        self.warnings.append(f"{where}: {message}")
        log.info("%s: %s", where, message)

    def error(self, line: int | None, message: str) -> EdsError:
        where = f"{self.source} line {line}" if line else self.source
        return EdsError(f"{where}: {message}")


def _read_sections(text: str, r: _Reader) -> dict[str, _Section]:
    sections: dict[str, _Section] = {}
    current: _Section | None = None
    for lineno, raw in enumerate(text.split("\n"), 1):
        line = raw.strip()
        if not line or line.startswith(";") or line.startswith("#"):
            continue
        m = _SECTION.match(line)
        if m:
            name = m.group("name").strip()
            key = name.lower()
            if key in sections:
                r.warn(lineno, f"section [{name}] appears twice (first at line {sections[key].line}); "
                               f"its keys are merged, the later ones win")
                current = sections[key]
            else:
                current = sections[key] = _Section(name, lineno)
            continue
        if "=" not in line:
            r.warn(lineno, f"expected 'Key=Value' or '[Section]', got {line[:60]!r}; line ignored")
            continue
        if current is None:
            r.warn(lineno, "'Key=Value' before the first [Section]; line ignored")
            continue
        key, value = line.split("=", 1)
        lkey = key.strip().lower()
        # ';' starts a comment (as configparser's inline_comment_prefixes in PyPI canopen),
        # but not in a name or a string value
        if lkey not in ("parametername", "description") and not value.lstrip().startswith('"'):
            value = value.split(";", 1)[0]
        current.keys[lkey] = (value.strip(), lineno)
        current.names[lkey] = key.strip()
    return sections


def _int(section: _Section, key: str, r: _Reader, default=None, required=False, strict=True) -> int | None:
    """An integer key; a missing one is ``default`` (an error if ``required``).  A bad one is
    an error if ``strict``, else a warning and ``default``."""
    value = section.get(key)
    if value is None or value == "":
        if required:
            raise r.error(section.line, f"[{section.name}] has no {key}")
        return default
    try:
        return dt.parse_int_text(value)
    except ValueError:
        message = f"[{section.name}] {key}={value[:40]!r} is not a number"
        if strict:
            raise r.error(section.line_of(key), message) from None
        r.warn(section.line_of(key), message + f"; {default} is used")
        return default


_EMPTY = {dt.VISIBLE_STRING: "", dt.UNICODE_STRING: "", dt.OCTET_STRING: b"", dt.DOMAIN: b""}


def _value(section: _Section, key: str, data_type: int, r: _Reader):
    """Parse DefaultValue/ParameterValue/LowLimit/HighLimit: ``(value, node_relative)``, or
    ``(None, False)`` when the key is missing or cannot be read (a warning says so)."""
    text = section.get(key)
    if text is None:
        return None, False
    relative = False
    numeric = data_type not in _EMPTY
    if numeric and _NODEID.search(text):          # $NODEID counts in numbers only, not in text
        relative = True
        text = _NODEID.sub("", text).replace("+", " ").strip() or "0"
    if data_type == dt.DOMAIN:
        clean = text.replace(" ", "")
        clean = clean[2:] if clean.lower().startswith("0x") else clean
        if not re.fullmatch(r"(?:[0-9A-Fa-f]{2})*", clean):
            # CANopenNode writes DefaultValue=0, PyPI's test set @ABCD: no data to read
            return b"", False
    try:
        return dt.parse_value(data_type, text), relative
    except (ValueError, CanOpenError) as exc:
        r.warn(section.line_of(key), f"[{section.name}] {key}={section.get(key)[:40]!r} is not a valid "
                                     f"{dt.TYPE_NAMES.get(data_type, hex(data_type))} value ({exc}); ignored")
        return None, False


def _data_type(section: _Section, r: _Reader, name: str, default: int | None = None) -> int:
    data_type = _int(section, "DataType", r, default, required=default is None)
    if dt.size_of(data_type) is None and data_type not in _EMPTY:
        r.warn(section.line_of("DataType"), f"[{section.name}] DataType 0x{data_type:04X} is not a CANopen "
                                            f"basic data type; {name} is read as DOMAIN (raw bytes)")
        data_type = dt.DOMAIN
    return data_type


def _make_var(section: _Section, index: int, sub: int, r: _Reader, *, data_type: int | None = None,
              name: str | None = None) -> Variable:
    name = name or section.get("ParameterName")
    if not name:
        name = f"Object {index:04X}" + (f" sub {sub}" if sub else "")
        r.warn(section.line, f"[{section.name}] has no ParameterName; it is called {name!r}")
    if data_type is None:
        data_type = _data_type(section, r, name)
    access = (section.get("AccessType") or "").strip().lower()
    if access not in _ACCESS:
        r.warn(section.line_of("AccessType"), f"[{section.name}] AccessType {section.get('AccessType')!r} "
                                              f"is not one of ro, wo, rw, rwr, rww, const; rw is used")
        access = "rw"
    default, relative = _value(section, "DefaultValue", data_type, r)
    if default is None:
        default = _EMPTY.get(data_type, 0.0 if data_type in (dt.REAL32, dt.REAL64) else 0)
    low, _ = _value(section, "LowLimit", data_type, r)
    high, _ = _value(section, "HighLimit", data_type, r)
    if data_type == dt.DOMAIN and _int(section, "DataType", r, dt.DOMAIN, strict=False) != dt.DOMAIN:
        # a type this package does not know (0x40: manufacturer specific), read as DOMAIN: its
        # numeric limits are kept as numbers for whoever knows the type
        low, high = (_int(section, key, r, None, strict=False) for key in ("LowLimit", "HighLimit"))
    pdo = bool(_int(section, "PDOMapping", r, 0, strict=False))
    var = Variable(index, sub, name, data_type, _ACCESS[access], default, pdo, low, high)
    var.node_relative = relative
    declared = _int(section, "DataType", r, data_type, strict=False)
    if declared != data_type and data_type == dt.DOMAIN:
        var.eds_data_type = declared         # written back as it was declared (dump_eds)
    var.default_raw = section.get("DefaultValue")
    factor = section.get("Factor")
    if factor:
        try:
            var.factor = float(factor)
        except ValueError:
            r.warn(section.line_of("Factor"), f"[{section.name}] Factor={factor[:40]!r} is not a number; ignored")
    var.unit = section.get("Unit") or ""
    var.description = section.get("Description") or ""
    # ParameterValue (a DCF's configured value) counts with or without [DeviceComissioning]
    value, vrel = _value(section, "ParameterValue", data_type, r)
    if value is not None:
        var.value, var.value_relative = value, vrel
        var.has_parameter_value = True
    else:
        var.value = var.default
    return var


def _bind(var: Variable, node_id: int | None) -> None:
    if node_id is None:
        return
    if getattr(var, "has_parameter_value", False):
        if getattr(var, "value_relative", False):
            var.value = var.value + node_id
    elif var.node_relative:
        var.value = var.default + node_id


def parse_eds(text: str, source: str = "<eds>", node_id: int | None = None) -> ObjectDictionary:
    """Parse EDS/DCF text.  ``node_id`` (or a DCF's [DeviceComissioning] NodeID) binds $NODEID.

    Lenient as PyPI canopen and CANopenNode are: what the file says inconsistently (a SubNumber
    that disagrees with the sub-objects, a listed object without a section, a value that cannot
    be read, a duplicate section ...) becomes a warning naming file and line in
    ``od.warnings``; only what cannot be understood (no DataType, a DataType that is not a
    number) raises :class:`EdsError`."""
    r = _Reader(source)
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    sections = _read_sections(text, r)
    if not sections:
        raise r.error(None, "no [Section] at all: this is not an EDS or DCF file")
    comm = sections.get("devicecomissioning") or sections.get("devicecommissioning")
    info = sections.get("deviceinfo")
    od = ObjectDictionary(info.get("ProductName", os.path.basename(source)) if info else os.path.basename(source))
    od.warnings = r.warnings
    if info is not None:
        od.device_info = {info.names[k]: v for k, (v, _) in info.keys.items()}
    if comm is not None and node_id is None:
        node_id = _int(comm, "NodeID", r, None, strict=False)
    dummy = sections.get("dummyusage")
    od.dummy_types = set()
    if dummy is not None:
        for i in range(1, 8):
            if _int(dummy, f"Dummy{i:04X}", r, 0, strict=False) == 1:
                od.dummy_types.add(i)

    listed: dict[int, tuple[_Section, int]] = {}
    for group in ("mandatoryobjects", "optionalobjects", "manufacturerobjects"):
        sec = sections.get(group)
        if sec is None:
            continue
        count = _int(sec, "SupportedObjects", r, 0, strict=False)
        if not 0 <= count <= 0xFFFF:
            r.warn(sec.line_of("SupportedObjects"), f"[{sec.name}] SupportedObjects={count} is not 0 ... 65535; "
                                                    f"the entries present are read")
            count = len([k for k in sec.keys if k.isdigit()])
        for i in range(1, count + 1):
            idx = _int(sec, str(i), r, None, strict=False)
            if idx is None:
                r.warn(sec.line, f"[{sec.name}] SupportedObjects={count} but there is no entry {i}")
                continue
            listed[idx] = (sec, sec.line_of(str(i)))
        extra = [k for k in sec.keys if k.isdigit() and int(k) > count]
        if extra:
            r.warn(sec.line_of(extra[0]), f"[{sec.name}] has entries beyond SupportedObjects={count}; "
                                          f"they are read too")
            for k in extra:
                idx = _int(sec, k, r, None, strict=False)
                if idx is not None:
                    listed[idx] = (sec, sec.line_of(k))

    objects = sorted((int(m.group("index"), 16), sec) for key, sec in sections.items()
                     if (m := _OBJ.match(sec.name)))
    subs: dict[int, list[tuple[int, _Section]]] = {}
    for key, sec in sections.items():
        m = _SUB.match(sec.name)
        if m:
            subs.setdefault(int(m.group("index"), 16), []).append((int(m.group("sub"), 16), sec))
    object_indices = {i for i, _ in objects}
    for idx, entries in sorted(subs.items()):
        if idx not in object_indices:
            sub, sec = entries[0]
            r.warn(sec.line, f"[{sec.name}] is a sub-object of 0x{idx:04X}, but there is no [{idx:04X}] "
                             f"section; ignored")
    for idx in sorted(set(listed) - object_indices):
        sec, line = listed[idx]
        r.warn(line, f"[{sec.name}] lists object 0x{idx:04X}, but there is no [{idx:04X}] section; ignored")
    for idx in sorted(object_indices - set(listed)):
        if listed and 0x1000 <= idx:
            sec = dict(objects)[idx]
            r.warn(sec.line, f"[{sec.name}] is not listed in [MandatoryObjects], [OptionalObjects] or "
                             f"[ManufacturerObjects]; it is read anyway")

    for idx, sec in objects:
        otype = _int(sec, "ObjectType", r, VAR, strict=False)
        if otype in (VAR, DOMAIN_OBJ):
            if otype == DOMAIN_OBJ and sec.get("DataType") is None:
                var = _make_var(sec, idx, 0, r, data_type=dt.DOMAIN)
            else:
                var = _make_var(sec, idx, 0, r)
            od.add(var)
        elif otype in (ARRAY, RECORD):
            name = sec.get("ParameterName")
            if not name:
                name = f"Object {idx:04X}"
                r.warn(sec.line, f"[{sec.name}] has no ParameterName; it is called {name!r}")
            rec = Record(idx, name, otype)
            compact = _int(sec, "CompactSubObj", r, 0, strict=False)
            if not 0 <= compact <= 255:     # sub-objects 1 ... 255 (sub-index 0 holds the count, 8 bits)
                r.warn(sec.line_of("CompactSubObj"), f"[{sec.name}] CompactSubObj={compact} is not 0 ... 255; "
                                                     f"ignored")
                compact = 0
            if compact:
                data_type = _data_type(sec, r, name)
                rec.add(Variable(idx, 0, "Number of entries", dt.UNSIGNED8, "ro", compact))
                names = sections.get(f"{idx:04x}name")
                template = _make_var(sec, idx, 1, r, data_type=data_type, name=name)
                for i in range(1, compact + 1):
                    sname = names.get(str(i)) if names is not None and names.get(str(i)) else f"{name}{i}"
                    v = copy.copy(template)
                    v.subindex, v.name = i, sname
                    rec.add(v)
            for sub, ssec in sorted(subs.get(idx, []), key=lambda e: e[0]):
                rec.add(_make_var(ssec, idx, sub, r))
            if not rec.subs:
                r.warn(sec.line, f"[{sec.name}] is an {('ARRAY', 'RECORD')[otype == RECORD]} without "
                                 f"sub-objects; ignored")
                continue
            sub_number = _int(sec, "SubNumber", r, None, strict=False)
            if sub_number is not None and not compact and sub_number != len(rec.subs):
                r.warn(sec.line_of("SubNumber"), f"[{sec.name}] SubNumber={sub_number} but {len(rec.subs)} "
                                                 f"sub-objects are defined; the sub-objects count")
            od.add(rec)
        elif otype in (0x5, 0x6, 0x0):   # DEFTYPE / DEFSTRUCT / NULL: type definitions, not data
            continue
        else:
            r.warn(sec.line_of("ObjectType"), f"[{sec.name}] ObjectType 0x{otype:X} is not VAR (7), ARRAY (8), "
                                              f"RECORD (9) or DOMAIN (2); ignored")
    for var in od.variables():
        _bind(var, node_id)
    return od


def load_eds(path, node_id: int | None = None) -> ObjectDictionary:
    """Read an EDS or DCF file into an ObjectDictionary (EdsError names file and line)."""
    from .files import FileRefused, read_regular

    path = os.fspath(path)
    try:
        data = read_regular(path, MAX_EDS_BYTES, "EDS file")   # a FIFO or a device is refused, never read
    except FileRefused as exc:
        raise EdsError(f"{path}: {exc.strerror}") from None
    except OSError as exc:
        raise EdsError(f"cannot read EDS file {path}: {exc.strerror or exc}") from None
    return parse_eds(decode_eds_bytes(data), path, node_id)


#: the largest EDS/DCF file read (the biggest real ones are a few MB)
MAX_EDS_BYTES = 64 * 1024 * 1024


def decode_eds_bytes(data: bytes) -> str:
    """EDS files are ASCII by the standard; in the world they are UTF-8 (UNICODE_STRING
    defaults, names) or Windows latin-1.  UTF-8 (with or without BOM) when it decodes, else
    latin-1."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _fmt_value(var: Variable, value, relative: bool) -> str:
    if var.data_type in (dt.VISIBLE_STRING, dt.UNICODE_STRING):
        return str(value)
    if var.data_type in (dt.OCTET_STRING, dt.DOMAIN) and not isinstance(value, int):
        return bytes(value).hex().upper()
    if var.data_type in (dt.REAL32, dt.REAL64):
        return repr(float(value))
    text = f"0x{int(value):X}" if (int(value) >= 0 and (var.data_type in (dt.UNSIGNED32, dt.UNSIGNED16)
                                                       or relative)) else str(int(value))
    return f"$NODEID+{text}" if relative else text


def _write_var(out, section: str, var: Variable, dcf: int | None):
    out.write(f"[{section}]\nParameterName={var.name}\nObjectType=0x7\n"
              f"DataType=0x{getattr(var, 'eds_data_type', var.data_type):04X}\n"
              f"AccessType={var.access}\n")
    if var.low is not None:
        out.write(f"LowLimit={_fmt_value(var, var.low, False)}\n")
    if var.high is not None:
        out.write(f"HighLimit={_fmt_value(var, var.high, False)}\n")
    out.write(f"DefaultValue={_fmt_value(var, var.default, var.node_relative)}\n")
    if dcf is not None:
        if var.node_relative and var.value in (var.default, var.default + dcf):
            out.write(f"ParameterValue={_fmt_value(var, var.default, True)}\n")
        else:
            out.write(f"ParameterValue={_fmt_value(var, var.value, False)}\n")
    out.write(f"PDOMapping={int(var.pdo_mapping)}\n\n")


def dump_eds(od: ObjectDictionary, file_name: str = "device.eds", *, dcf_node_id: int | None = None,
             created: _dt.datetime | None = None) -> str:
    """EDS text for ``od`` (a DCF with ParameterValue entries if ``dcf_node_id`` is given)."""
    created = created or _dt.datetime(2026, 1, 1, 0, 0)
    dcf = dcf_node_id is not None
    out = io.StringIO()
    out.write(f"; {'DCF' if dcf else 'EDS'} written by Mobile Robot Studio (canopen.eds)\n")
    out.write(f"[FileInfo]\nFileName={file_name}\nFileVersion=1\nFileRevision=0\nEDSVersion=4.0\n"
              f"Description={od.name}\nCreationTime={created:%I:%M%p}\nCreationDate={created:%m-%d-%Y}\n"
              f"CreatedBy=Mobile Robot Studio\n\n")
    info = {"VendorName": "", "VendorNumber": "0", "ProductName": od.name, "ProductNumber": "0",
            "RevisionNumber": "0", "OrderCode": ""}
    info.update(od.device_info)
    out.write("[DeviceInfo]\n")
    for key in ("VendorName", "VendorNumber", "ProductName", "ProductNumber", "RevisionNumber", "OrderCode"):
        out.write(f"{key}={info[key]}\n")
    for rate in (10, 20, 50, 125, 250, 500, 800, 1000):
        out.write(f"BaudRate_{rate}=1\n")
    n_rx = sum(1 for i in od if 0x1400 <= i <= 0x15FF)
    n_tx = sum(1 for i in od if 0x1800 <= i <= 0x19FF)
    out.write(f"SimpleBootUpMaster=0\nSimpleBootUpSlave=1\nGranularity=8\nDynamicChannelsSupported=0\n"
              f"GroupMessaging=0\nNrOfRXPDO={n_rx}\nNrOfTXPDO={n_tx}\nLSS_Supported=1\n\n")
    out.write("[DummyUsage]\n" + "".join(f"Dummy{i:04X}=0\n" for i in range(1, 8)) + "\n")
    out.write("[Comments]\nLines=0\n\n")
    if dcf:
        out.write(f"[DeviceComissioning]\nNodeID={dcf_node_id}\nBaudrate=500\n\n")
    mandatory = [i for i in (0x1000, 0x1001, 0x1018) if i in od.objects]
    optional = [i for i in od if 0x1000 <= i <= 0x1FFF and i not in mandatory] + \
               [i for i in od if 0x6000 <= i <= 0x9FFF]
    manufacturer = [i for i in od if 0x2000 <= i <= 0x5FFF]
    for title, group in (("MandatoryObjects", mandatory), ("OptionalObjects", optional),
                         ("ManufacturerObjects", manufacturer)):
        out.write(f"[{title}]\nSupportedObjects={len(group)}\n")
        out.write("".join(f"{n}=0x{idx:04X}\n" for n, idx in enumerate(group, 1)) + "\n")
    for idx in mandatory + optional + manufacturer:
        obj = od.objects[idx]
        if isinstance(obj, Variable):
            _write_var(out, f"{idx:04X}", obj, dcf_node_id)
        else:
            out.write(f"[{idx:04X}]\nParameterName={obj.name}\nObjectType=0x{obj.object_type:X}\n"
                      f"SubNumber={len(obj.subs)}\n\n")
            for sub in sorted(obj.subs):
                _write_var(out, f"{idx:04X}sub{sub:X}", obj.subs[sub], dcf_node_id)
    return out.getvalue()


def save_eds(od: ObjectDictionary, path, **kwargs) -> None:
    """Write ``od`` as an EDS file (Latin-1, CR LF) by the one output rule (``canopen.files``:
    atomically, a link's target written, a device, FIFO or folder refused with ``FileRefused``)."""
    from .files import atomic_write

    path = os.fspath(path)
    text = dump_eds(od, os.path.basename(path), **kwargs)
    atomic_write(path, text.replace("\n", "\r\n").encode("latin-1"), what="EDS file")
