"""EDS / DCF files (CiA 306, the INI format) to and from :class:`~canopen.od.ObjectDictionary`.

>>> od = load_eds("drive.eds")                 # doctest: +SKIP
>>> od.find("Statusword").index                # doctest: +SKIP
24641

Errors name the file, the line and the field (:class:`~canopen.errors.EdsError`).
"""
from __future__ import annotations

import datetime as _dt
import io
import os
import re

from . import datatypes as dt
from .errors import CanOpenError, EdsError
from .od import ARRAY, DOMAIN_OBJ, RECORD, VAR, ObjectDictionary, Record, Variable

_SECTION = re.compile(r"^\[(?P<name>[^\]]+)\]\s*$")
_OBJ = re.compile(r"^(?P<index>[0-9A-Fa-f]{4})$")
_SUB = re.compile(r"^(?P<index>[0-9A-Fa-f]{4})sub(?P<sub>[0-9A-Fa-f]{1,2})$", re.IGNORECASE)
_NODEID = re.compile(r"\$NODEID", re.IGNORECASE)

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


def _read_sections(text: str, source: str) -> dict[str, _Section]:
    sections: dict[str, _Section] = {}
    current: _Section | None = None
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line.startswith(";") or line.startswith("#"):
            continue
        m = _SECTION.match(line)
        if m:
            name = m.group("name").strip()
            key = name.lower()
            if key in sections:
                raise EdsError(f"{source} line {lineno}: section [{name}] appears twice "
                               f"(first at line {sections[key].line})")
            current = sections[key] = _Section(name, lineno)
            continue
        if "=" not in line:
            raise EdsError(f"{source} line {lineno}: expected 'Key=Value' or '[Section]', got {line!r}")
        if current is None:
            raise EdsError(f"{source} line {lineno}: 'Key=Value' before the first [Section]")
        key, value = line.split("=", 1)
        value = value.split(";", 1)[0].strip() if not key.strip().lower() == "parametername" else value.strip()
        current.keys[key.strip().lower()] = (value, lineno)
        current.names[key.strip().lower()] = key.strip()
    return sections


def _int(section: _Section, key: str, source: str, default=None, required=False) -> int | None:
    value = section.get(key)
    if value is None or value == "":
        if required:
            raise EdsError(f"{source} line {section.line}: [{section.name}] has no {key}")
        return default
    try:
        return int(value, 0)
    except ValueError:
        raise EdsError(f"{source} line {section.line_of(key)}: [{section.name}] {key}={value!r} "
                       f"is not a number") from None


def _value(section: _Section, key: str, data_type: int, source: str):
    """Parse DefaultValue/ParameterValue/LowLimit/HighLimit; returns (value, node_relative)."""
    text = section.get(key)
    if text is None:
        return None, False
    relative = False
    if _NODEID.search(text):
        relative = True
        text = _NODEID.sub("", text).replace("+", " ").strip() or "0"
    try:
        return dt.parse_value(data_type, text), relative
    except (ValueError, CanOpenError) as exc:
        raise EdsError(f"{source} line {section.line_of(key)}: [{section.name}] {key}={section.get(key)!r} "
                       f"is not a valid {dt.TYPE_NAMES.get(data_type, hex(data_type))} value ({exc})") from None


def _make_var(section: _Section, index: int, sub: int, source: str, dcf: bool) -> Variable:
    name = section.get("ParameterName")
    if not name:
        raise EdsError(f"{source} line {section.line}: [{section.name}] has no ParameterName")
    data_type = _int(section, "DataType", source, required=True)
    if dt.size_of(data_type) is None and data_type not in (dt.VISIBLE_STRING, dt.OCTET_STRING,
                                                          dt.UNICODE_STRING, dt.DOMAIN):
        raise EdsError(f"{source} line {section.line_of('DataType')}: [{section.name}] DataType "
                       f"0x{data_type:04X} is not a supported CANopen data type")
    access = (section.get("AccessType") or "").strip().lower()
    if access not in _ACCESS:
        raise EdsError(f"{source} line {section.line_of('AccessType')}: [{section.name}] AccessType "
                       f"{section.get('AccessType')!r} must be one of ro, wo, rw, rwr, rww, const")
    default, relative = _value(section, "DefaultValue", data_type, source)
    if default is None:
        default = "" if data_type in (dt.VISIBLE_STRING, dt.UNICODE_STRING) else \
            b"" if data_type in (dt.OCTET_STRING, dt.DOMAIN) else 0
    low, _ = _value(section, "LowLimit", data_type, source)
    high, _ = _value(section, "HighLimit", data_type, source)
    pdo = bool(_int(section, "PDOMapping", source, 0))
    var = Variable(index, sub, name, data_type, _ACCESS[access], default, pdo, low, high)
    var.node_relative = relative
    if dcf:
        value, vrel = _value(section, "ParameterValue", data_type, source)
        if value is not None:
            var.default = value
            var.node_relative = vrel
    var.value = var.default
    return var


def parse_eds(text: str, source: str = "<eds>", node_id: int | None = None) -> ObjectDictionary:
    """Parse EDS/DCF text.  ``node_id`` (or a DCF's [DeviceComissioning] NodeID) binds $NODEID."""
    sections = _read_sections(text, source)
    dcf = "devicecomissioning" in sections or "devicecommissioning" in sections
    info = sections.get("deviceinfo")
    od = ObjectDictionary(info.get("ProductName", os.path.basename(source)) if info else os.path.basename(source))
    if info is not None:
        od.device_info = {info.names[k]: v for k, (v, _) in info.keys.items()}
    if dcf and node_id is None:
        comm = sections.get("devicecomissioning") or sections.get("devicecommissioning")
        node_id = _int(comm, "NodeID", source)

    listed: set[int] = set()
    for group in ("mandatoryobjects", "optionalobjects", "manufacturerobjects"):
        sec = sections.get(group)
        if sec is None:
            continue
        count = _int(sec, "SupportedObjects", source, 0)
        for i in range(1, count + 1):
            idx = _int(sec, str(i), source)
            if idx is None:
                raise EdsError(f"{source} line {sec.line}: [{sec.name}] lists {count} objects but has no entry {i}")
            listed.add(idx)

    objects = sorted((int(m.group("index"), 16), sec) for key, sec in sections.items()
                     if (m := _OBJ.match(sec.name)))
    subs: dict[int, list[tuple[int, _Section]]] = {}
    for key, sec in sections.items():
        m = _SUB.match(sec.name)
        if m:
            subs.setdefault(int(m.group("index"), 16), []).append((int(m.group("sub"), 16), sec))
    object_indices = {i for i, _ in objects}
    for idx, entries in subs.items():
        if idx not in object_indices:
            sub, sec = entries[0]
            raise EdsError(f"{source} line {sec.line}: [{sec.name}] is a sub-object of 0x{idx:04X}, "
                           f"but there is no [{idx:04X}] section")
    for idx in sorted(listed - object_indices):
        raise EdsError(f"{source}: object 0x{idx:04X} is listed as supported but has no [{idx:04X}] section")

    for idx, sec in objects:
        otype = _int(sec, "ObjectType", source, VAR)
        if otype in (VAR, DOMAIN_OBJ):
            var = _make_var(sec, idx, 0, source, dcf)
            if otype == DOMAIN_OBJ and sec.get("DataType") is None:
                var.data_type = dt.DOMAIN
            od.add(var)
        elif otype in (ARRAY, RECORD):
            name = sec.get("ParameterName")
            if not name:
                raise EdsError(f"{source} line {sec.line}: [{sec.name}] has no ParameterName")
            rec = Record(idx, name, otype)
            compact = _int(sec, "CompactSubObj", source, 0)
            if compact:
                data_type = _int(sec, "DataType", source, required=True)
                rec.add(Variable(idx, 0, "Number of entries", dt.UNSIGNED8, "ro", compact))
                names = sections.get(f"{idx:04x}name")
                access = (sec.get("AccessType") or "rw").lower()
                pdo = bool(_int(sec, "PDOMapping", source, 0))
                for i in range(1, compact + 1):
                    sname = names.get(str(i)) if names is not None and names.get(str(i)) else f"{name}{i}"
                    rec.add(Variable(idx, i, sname, data_type, _ACCESS.get(access, "rw"),
                                     0 if dt.size_of(data_type) else b"", pdo))
            for sub, ssec in sorted(subs.get(idx, []), key=lambda e: e[0]):
                rec.add(_make_var(ssec, idx, sub, source, dcf))
            if not rec.subs:
                raise EdsError(f"{source} line {sec.line}: [{sec.name}] is an {('ARRAY', 'RECORD')[otype == RECORD]} "
                               f"without sub-objects")
            sub_number = _int(sec, "SubNumber", source)
            if sub_number is not None and not compact and sub_number != len(rec.subs):
                raise EdsError(f"{source} line {sec.line_of('SubNumber')}: [{sec.name}] SubNumber={sub_number} "
                               f"but {len(rec.subs)} sub-objects are defined")
            od.add(rec)
        elif otype in (0x5, 0x6, 0x0):   # DEFTYPE / DEFSTRUCT / NULL: type definitions, not data
            continue
        else:
            raise EdsError(f"{source} line {sec.line_of('ObjectType')}: [{sec.name}] ObjectType 0x{otype:X} "
                           f"is not VAR (7), ARRAY (8), RECORD (9) or DOMAIN (2)")
    if node_id is not None:
        for var in od.variables():
            if var.node_relative:
                var.value = var.default + node_id
    return od


def load_eds(path, node_id: int | None = None) -> ObjectDictionary:
    """Read an EDS or DCF file into an ObjectDictionary (EdsError names file and line)."""
    path = os.fspath(path)
    try:
        with open(path, encoding="latin-1") as fh:
            text = fh.read()
    except OSError as exc:
        raise EdsError(f"cannot read EDS file {path}: {exc.strerror or exc}") from None
    return parse_eds(text, path, node_id)


def _fmt_value(var: Variable, value, relative: bool) -> str:
    if var.data_type in (dt.VISIBLE_STRING, dt.UNICODE_STRING):
        return str(value)
    if var.data_type in (dt.OCTET_STRING, dt.DOMAIN):
        return bytes(value).hex().upper()
    if var.data_type in (dt.REAL32, dt.REAL64):
        return repr(float(value))
    text = f"0x{int(value):X}" if (int(value) >= 0 and (var.data_type in (dt.UNSIGNED32, dt.UNSIGNED16)
                                                       or relative)) else str(int(value))
    return f"$NODEID+{text}" if relative else text


def _write_var(out, section: str, var: Variable, dcf: int | None):
    out.write(f"[{section}]\nParameterName={var.name}\nObjectType=0x7\nDataType=0x{var.data_type:04X}\n"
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
    path = os.fspath(path)
    text = dump_eds(od, os.path.basename(path), **kwargs)
    with open(path, "w", encoding="latin-1", newline="\r\n") as fh:
        fh.write(text)
