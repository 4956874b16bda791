"""A small, safe XML reader that remembers line numbers.

Project files come from anyone, so this parser refuses every DTD (``<!DOCTYPE``) and entity
declaration outright -- nothing is expanded, nothing external is fetched -- and it records the
line each element starts on, so that errors can say ``world.xml:12: ...``.  It builds ordinary
``xml.etree.ElementTree`` elements (a subclass with a ``line`` attribute), which the standard
library then serialises.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from xml.parsers import expat


#: at most this many elements in one document: a few KiB of deflated ``<a/><a/>...`` must not
#: become gigabytes of element objects (every element costs a few hundred bytes in memory)
MAX_ELEMENTS = 200_000
#: at most this deep: project documents are four levels deep; unknown elements are kept and
#: written back, so a deep nest would otherwise overflow the stack on save
MAX_DEPTH = 64
#: at most this many attributes on one element and in one document: expat builds an element's
#: attributes as a dict before any handler runs, so 2.5 million of them (5.7 MB deflated) used to
#: cost 674 MB and half a minute; 500 000 is 2.5 per element at the element bound
MAX_ATTRIBUTES = 256
MAX_DOC_ATTRIBUTES = 500_000
#: at most this many bytes in one start tag, comment or processing instruction (the data is fed
#: to expat in chunks and a token still open after this many bytes is refused: it bounds the
#: size of one element's attributes before expat builds them)
MAX_TOKEN_BYTES = 1 << 20
_CHUNK = 1 << 16


class XmlError(Exception):
    def __init__(self, line: int, message: str):
        super().__init__(message)
        self.line = line
        self.message = message


class LElement(ET.Element):
    """An element that knows the line it started on."""

    line: int = 0


def parse(data: bytes, *, max_elements: int = MAX_ELEMENTS, max_depth: int = MAX_DEPTH,
          max_attributes: int = MAX_ATTRIBUTES, max_doc_attributes: int = MAX_DOC_ATTRIBUTES,
          max_token: int = MAX_TOKEN_BYTES) -> LElement:
    """Parse ``data`` into an element tree; raise :class:`XmlError` with a line number.

    The work is bounded by the input: at most ``max_elements`` elements, ``max_depth`` levels,
    ``max_attributes`` attributes on one element and ``max_doc_attributes`` in all, and no start
    tag (or comment) longer than ``max_token`` bytes.
    """
    parser = expat.ParserCreate(namespace_separator=None)
    count = [0]
    attributes = [0]
    stack: list[LElement] = []
    root: list[LElement] = []
    text: list[str] = []

    def flush_text() -> None:
        if not stack:
            text.clear()
            return
        s = "".join(text)
        text.clear()
        cur = stack[-1]
        if len(cur):
            last = cur[-1]
            last.tail = (last.tail or "") + s
        else:
            cur.text = (cur.text or "") + s

    def start(tag: str, attrs: dict[str, str]) -> None:
        flush_text()
        count[0] += 1
        if count[0] > max_elements:
            raise XmlError(parser.CurrentLineNumber, f"more than {max_elements} elements in one document; refused")
        if len(stack) >= max_depth:
            raise XmlError(parser.CurrentLineNumber, f"elements nested more than {max_depth} deep; refused")
        if len(attrs) > max_attributes:
            raise XmlError(parser.CurrentLineNumber, f"<{tag[:40]}> has {len(attrs)} attributes, more than "
                                                     f"{max_attributes}; refused")
        attributes[0] += len(attrs)
        if attributes[0] > max_doc_attributes:
            raise XmlError(parser.CurrentLineNumber, f"more than {max_doc_attributes} attributes in one document; "
                                                     "refused")
        el = LElement(tag, attrs)
        el.line = parser.CurrentLineNumber
        if stack:
            stack[-1].append(el)
        else:
            root.append(el)
        stack.append(el)

    def end(tag: str) -> None:
        flush_text()
        stack.pop()

    def chars(data: str) -> None:
        text.append(data)

    def refuse_doctype(*_args) -> None:
        raise XmlError(parser.CurrentLineNumber, "DTDs and entity declarations are not allowed in project files")

    def refuse_entity(*_args) -> None:
        raise XmlError(parser.CurrentLineNumber, "XML entities are not allowed in project files")

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    parser.StartDoctypeDeclHandler = refuse_doctype
    parser.EntityDeclHandler = refuse_entity
    parser.UnparsedEntityDeclHandler = refuse_entity
    parser.ExternalEntityRefHandler = refuse_entity
    parser.SkippedEntityHandler = refuse_entity
    parser.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        fed = 0
        for i in range(0, len(data), _CHUNK):
            piece = data[i:i + _CHUNK]
            parser.Parse(piece, False)
            fed += len(piece)
            if fed - max(parser.CurrentByteIndex, 0) > max_token + _CHUNK:
                raise XmlError(parser.CurrentLineNumber, f"a tag or comment longer than {max_token // 1024} KiB; "
                                                         "refused")
        parser.Parse(b"", True)
    except XmlError:
        raise
    except expat.ExpatError as e:
        raise XmlError(e.lineno, f"malformed XML: {expat.ErrorString(e.code)} (column {e.offset + 1})") from None
    except (UnicodeError, LookupError, ValueError, OverflowError) as e:  # e.g. an encoding declaration expat cannot use
        raise XmlError(parser.CurrentLineNumber or 1, f"cannot decode the XML: {e or type(e).__name__}") from None
    if not root:
        raise XmlError(1, "no XML element found")
    return root[0]


def to_bytes(root: ET.Element) -> bytes:
    """Serialise with an XML declaration and two-space indentation."""
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"

