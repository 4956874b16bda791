"""Object dictionaries: variables, arrays and records addressed by index or by name.

An :class:`ObjectDictionary` is what an EDS/DCF file describes (see :mod:`canopen.eds`); the
simulated devices keep their live values in one.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

from . import datatypes as dt
from .errors import CanOpenError, ObjectDictionaryError

VAR = 7
ARRAY = 8
RECORD = 9
DOMAIN_OBJ = 2

ACCESS_TYPES = ("ro", "wo", "rw", "rwr", "rww", "const")


@dataclass
class Variable:
    """One object (or sub-object) with a data type, access type and a value."""

    index: int
    subindex: int
    name: str
    data_type: int
    access: str = "rw"
    default: object = 0
    pdo_mapping: bool = False
    low: object = None
    high: object = None
    parent: "Record | None" = field(default=None, repr=False, compare=False)
    value: object = None
    #: the default is relative to the node id (EDS ``$NODEID+0x180``)
    node_relative: bool = False
    #: EDS extras as PyPI canopen reads them: physical value = raw * factor, in unit
    factor: float = 1.0
    unit: str = ""
    description: str = ""
    value_descriptions: dict = field(default_factory=dict, compare=False)
    #: DefaultValue as written in the EDS (None: none given or not from an EDS)
    default_raw: str | None = field(default=None, compare=False)

    def __post_init__(self):
        if self.access not in ACCESS_TYPES:
            raise CanOpenError(f"object 0x{self.index:04X}:{self.subindex} has unknown access type {self.access!r}")
        if self.value is None:
            self.value = copy.copy(self.default)

    @property
    def readable(self) -> bool:
        return self.access != "wo"

    @property
    def writable(self) -> bool:
        return self.access in ("wo", "rw", "rwr", "rww")

    @property
    def size(self) -> int | None:
        return dt.size_of(self.data_type)

    @property
    def qualified_name(self) -> str:
        return f"{self.parent.name}.{self.name}" if self.parent is not None else self.name

    def encode(self, value) -> bytes:
        try:
            return dt.encode(self.data_type, value)
        except CanOpenError as exc:
            raise CanOpenError(f"object 0x{self.index:04X}:{self.subindex} ({self.qualified_name}): {exc}") from None

    def decode(self, raw: bytes):
        try:
            return dt.decode(self.data_type, raw)
        except CanOpenError as exc:
            raise CanOpenError(f"object 0x{self.index:04X}:{self.subindex} ({self.qualified_name}): {exc}") from None

    def check_range(self, value) -> int | None:
        """None if ``value`` is within low/high limits, else the SDO abort code."""
        from . import sdo
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                return sdo.ABORT_VALUE_LOW
            if self.high is not None and value > self.high:
                return sdo.ABORT_VALUE_HIGH
        return None


@dataclass
class Record:
    """An ARRAY or RECORD object: sub-index 0 (number of entries) plus sub-objects."""

    index: int
    name: str
    object_type: int = RECORD
    subs: dict[int, Variable] = field(default_factory=dict)

    def add(self, var: Variable) -> Variable:
        var.parent = self
        var.index = self.index
        self.subs[var.subindex] = var
        return var

    def __getitem__(self, key) -> Variable:
        if isinstance(key, int):
            try:
                return self.subs[key]
            except KeyError:
                raise ObjectDictionaryError(f"object 0x{self.index:04X} ({self.name}) has no sub-index {key}") from None
        for var in self.subs.values():
            if var.name.lower() == str(key).lower():
                return var
        raise ObjectDictionaryError(f"object 0x{self.index:04X} ({self.name}) has no entry named {key!r}")

    def __iter__(self):
        return iter(sorted(self.subs))


class ObjectDictionary:
    """Objects by index; lookups by index, ``(index, sub)``, or name (case-insensitive).

    Names may be qualified with a dot: ``od.find("Identity object.Vendor-ID")``.
    """

    def __init__(self, name: str = ""):
        self.name = name
        self.objects: dict[int, Variable | Record] = {}
        self.device_info: dict[str, str] = {}
        self.comments: dict[int, str] = {}
        #: what an EDS reader found inconsistent ("FILE line N: ..."), see canopen.eds
        self.warnings: list[str] = []
        #: data types usable as dummy PDO mapping entries (EDS [DummyUsage])
        self.dummy_types: set[int] = set()

    # building -------------------------------------------------------------------------------
    def add(self, obj: Variable | Record) -> Variable | Record:
        self.objects[obj.index] = obj
        return obj

    def add_var(self, index, name, data_type, access="rw", default=0, pdo=False, low=None, high=None) -> Variable:
        return self.add(Variable(index, 0, name, data_type, access, default, pdo, low, high))

    def add_record(self, index, name, entries, object_type=RECORD) -> Record:
        """``entries``: list of (subindex, name, data_type, access, default[, pdo]).
        Sub-index 0 is added automatically if missing (number of entries, u8 ro)."""
        rec = Record(index, name, object_type)
        if not any(e[0] == 0 for e in entries):
            rec.add(Variable(index, 0, "Number of entries" if object_type == RECORD else "Highest sub-index supported",
                             dt.UNSIGNED8, "ro", max(e[0] for e in entries)))
        for e in entries:
            sub, sname, dtype, access, default = e[:5]
            pdo = e[5] if len(e) > 5 else False
            rec.add(Variable(index, sub, sname, dtype, access, default, pdo))
        return self.add(rec)

    def bind_node_id(self, node_id: int, area: tuple[int, int] = (0, 0xFFFF)) -> None:
        """Reset the variables with index in ``area`` to their defaults; node-relative ones
        (``$NODEID+...``) get the default plus ``node_id``."""
        for var in self.variables():
            if not area[0] <= var.index <= area[1]:
                continue
            var.value = copy.copy(var.default)
            if var.node_relative:
                var.value = var.default + node_id

    def copy(self) -> "ObjectDictionary":
        return copy.deepcopy(self)

    # lookup ---------------------------------------------------------------------------------
    def __contains__(self, key) -> bool:
        try:
            self.find(key)
        except ObjectDictionaryError:
            return False
        return True

    def __getitem__(self, key):
        if isinstance(key, tuple):
            return self.find(*key)
        if isinstance(key, int):
            try:
                return self.objects[key]
            except KeyError:
                raise ObjectDictionaryError(f"object 0x{key:04X} does not exist in {self._label()}") from None
        return self._by_name(str(key))

    def __iter__(self):
        return iter(sorted(self.objects))

    def __len__(self):
        return len(self.objects)

    def _label(self):
        return f"the object dictionary of {self.name}" if self.name else "the object dictionary"

    def _by_name(self, name: str):
        low = name.strip().lower()
        for obj in self.objects.values():
            if obj.name.lower() == low:
                return obj
        if "." in name:
            head, tail = name.split(".", 1)
            parent = self._by_name(head)
            if isinstance(parent, Record):
                return parent[tail]
        raise ObjectDictionaryError(f"no object named {name!r} in {self._label()}")

    def find(self, key, subindex: int | None = None) -> Variable:
        """The :class:`Variable` for an index (+ sub-index) or a (qualified) name.
        A record given without sub-index is an error unless it is looked up by a sub name."""
        obj = self[key] if not isinstance(key, int) else self.objects.get(key)
        if obj is None:
            raise ObjectDictionaryError(f"object 0x{key:04X} does not exist in {self._label()}")
        if isinstance(obj, Variable):
            if subindex not in (None, 0) and obj.parent is None:
                raise ObjectDictionaryError(
                    f"object 0x{obj.index:04X} ({obj.name}) is a variable; it has no sub-index {subindex}")
            return obj
        if subindex is None:
            raise ObjectDictionaryError(
                f"object 0x{obj.index:04X} ({obj.name}) is a record: give a sub-index or a name like "
                f"'{obj.name}.{next(iter(obj.subs.values())).name}'")
        return obj[subindex]

    def get(self, index: int, subindex: int = 0) -> Variable | None:
        """Variable at ``index:subindex`` or None (no exceptions; for SDO servers)."""
        obj = self.objects.get(index)
        if obj is None:
            return None
        if isinstance(obj, Variable):
            return obj if subindex == 0 else None
        return obj.subs.get(subindex)

    def variables(self):
        for index in sorted(self.objects):
            obj = self.objects[index]
            if isinstance(obj, Variable):
                yield obj
            else:
                for sub in sorted(obj.subs):
                    yield obj.subs[sub]
