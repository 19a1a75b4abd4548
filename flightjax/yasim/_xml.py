"""A safe reader for YASim aircraft files: XML text -> a small element tree with lines.

Nothing in a file is executed or fetched. The text is parsed by defusedxml's expat SAX
driver with every DTD, entity declaration and external reference forbidden: a file that
contains one (a "billion laughs" bomb, an external entity pointing at a local file or a
URL) is refused with an :class:`~flightjax.InputError`, as is malformed XML (with its line)
and a file over :data:`MAX_FILE_BYTES`.

YASim reads numbers with C's ``atof`` (the longest numeric prefix; ``"junk"`` is 0 and
``"12deg"`` is 12) and booleans as ``"true"`` or ``atol(value) != 0``. flightjax keeps that
meaning for well-formed values (``"5e1"`` is 50, ``" 2.5 "`` is 2.5, ``"0"``/``"1"``/
``"true"``/``"false"`` are booleans) and refuses everything YASim would silently read as
garbage: :func:`number`, :func:`integer` and :func:`boolean` raise an ``InputError`` that
names the file, the line, the element and the attribute, and says what YASim would have
read (docs/yasim.md, section 2).
"""

from __future__ import annotations

import io
import math
import os
import re
import xml.sax
import xml.sax.handler
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import defusedxml
import defusedxml.expatreader

from .._validation import InputError

__all__ = ["Element", "YasimWarning", "MAX_FILE_BYTES", "read_file", "read_text",
           "iter_document", "number", "integer", "boolean", "c_atof", "c_atol"]

#: Largest aircraft file accepted (bytes); the largest FlightGear YASim files are ~50 kB.
MAX_FILE_BYTES = 4 * 1024 * 1024


class YasimWarning(UserWarning):
    """Something in a YASim file that flightjax reads differently from what a reader of the
    file may expect, or does not model (unread attributes, gear contact, hitches, ...)."""


@dataclass(frozen=True, eq=False)
class Element:
    """One XML element: `tag`, `attributes` (name -> string, read-only), `children` (in
    document order), the `line` and `column` of its start tag (1-based line) and the
    `source` (file name) for messages."""

    tag: str
    attributes: Mapping[str, str]
    line: int
    column: int
    source: str
    children: tuple[Element, ...] = field(default=())

    def where(self) -> str:
        """``"file.xml, line 12, <wing>"``: the start of every message about it."""
        return f"{self.source}, line {self.line}, <{self.tag}>"

    def has(self, name: str) -> bool:
        """Whether the attribute is present (whatever its value)."""
        return name in self.attributes


def iter_document(root: Element) -> Iterator[Element]:
    """Every element in document (start-tag) order, the root first.

    YASim acts on start tags in this order and ignores the nesting.
    """
    stack = [root]
    while stack:
        el = stack.pop()
        yield el
        stack.extend(reversed(el.children))


class _TreeBuilder(xml.sax.handler.ContentHandler):
    def __init__(self, source: str):
        super().__init__()
        self.source = source
        self.locator = None
        self.stack: list[tuple[str, dict, int, int, list]] = []
        self.root: Element | None = None

    def setDocumentLocator(self, locator):  # noqa: N802 (SAX's name)
        self.locator = locator

    def startElement(self, name, attrs):  # noqa: N802
        line = self.locator.getLineNumber() if self.locator else 0
        col = self.locator.getColumnNumber() if self.locator else 0
        self.stack.append((name, dict(attrs.items()), line, col + 1, []))

    def endElement(self, name):  # noqa: N802
        tag, attrs, line, col, children = self.stack.pop()
        el = Element(tag, MappingProxyType(attrs), line, col, self.source, tuple(children))
        if self.stack:
            self.stack[-1][4].append(el)
        else:
            self.root = el


def read_text(data: bytes | str, source: str = "<string>") -> Element:
    """Parse XML text (bytes, or a str) into its root :class:`Element`.

    Raises :class:`~flightjax.InputError` (the message starts with `source` and the line)
    for text over :data:`MAX_FILE_BYTES`, malformed XML, and any DTD, entity declaration or
    external reference.
    """
    if isinstance(data, str):
        data = data.encode("utf-8")
        # a str has no encoding of its own: drop a declared one (it would be wrong now)
        data = re.sub(rb"^(\s*<\?xml[^>]*?)\s+encoding\s*=\s*(['\"])[^'\"]*\2", rb"\1", data)
    if len(data) > MAX_FILE_BYTES:
        raise InputError(f"{source}: the file is {len(data)} bytes; YASim files are limited "
                         f"to {MAX_FILE_BYTES} bytes")
    handler = _TreeBuilder(source)
    parser = defusedxml.expatreader.create_parser(
        forbid_dtd=True, forbid_entities=True, forbid_external=True)
    parser.setFeature(xml.sax.handler.feature_namespaces, False)
    parser.setFeature(xml.sax.handler.feature_external_ges, False)
    parser.setFeature(xml.sax.handler.feature_external_pes, False)
    parser.setContentHandler(handler)
    try:
        parser.parse(io.BytesIO(data))
    except xml.sax.SAXParseException as e:
        raise InputError(f"{source}, line {e.getLineNumber()}, column "
                         f"{e.getColumnNumber() + 1}: not well-formed XML: "
                         f"{e.getMessage()}") from None
    except defusedxml.DTDForbidden as e:
        line = handler.locator.getLineNumber() if handler.locator else "?"
        raise InputError(f"{source}, line {line}: a document type declaration "
                         f"(<!DOCTYPE {e.name}>) is not allowed: flightjax reads no DTD, "
                         "entity or external reference") from None
    except defusedxml.EntitiesForbidden as e:
        line = handler.locator.getLineNumber() if handler.locator else "?"
        raise InputError(f"{source}, line {line}: an entity declaration ({e.name!r}) is "
                         "not allowed: flightjax reads no DTD, entity or external "
                         "reference") from None
    except defusedxml.ExternalReferenceForbidden as e:
        line = handler.locator.getLineNumber() if handler.locator else "?"
        raise InputError(f"{source}, line {line}: an external reference "
                         f"({e.sysid or e.pubid!r}) is not allowed: flightjax fetches "
                         "nothing") from None
    except defusedxml.DefusedXmlException as e:  # pragma: no cover (any other refusal)
        raise InputError(f"{source}: refused: {e}") from None
    except (UnicodeError, LookupError) as e:
        raise InputError(f"{source}: cannot decode the text: {e}") from None
    if handler.root is None:  # pragma: no cover (expat reports an empty document)
        raise InputError(f"{source}: no root element")
    return handler.root


def read_file(path: str | os.PathLike) -> Element:
    """Read and parse an aircraft file; see :func:`read_text`."""
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            raise InputError(f"{path}: the file is {size} bytes; YASim files are limited "
                             f"to {MAX_FILE_BYTES} bytes")
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise InputError(f"{path}: cannot read the file: {e.strerror or e}") from None
    return read_text(data, os.path.basename(path))


# --------------------------------------------------------------------------- values

# C strtod's decimal and hexadecimal forms (without inf/nan: flightjax refuses those)
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_HEX = re.compile(r"[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?\d+)?")
_ATOF_PREFIX = re.compile(
    r"[+-]?(?:0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?\d+)?"
    r"|(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|inf(?:inity)?|nan)", re.IGNORECASE)
_INT = re.compile(r"[+-]?\d+")
_C_SPACE = " \t\n\r\f\v"


def _hex_float(s: str) -> float:
    sign = -1.0 if s.startswith("-") else 1.0
    body = s.lstrip("+-")
    if "p" not in body.lower():
        body += "p0"
    return sign * float.fromhex(body)


def c_atof(text: str) -> float:
    """What C's ``atof`` reads: the longest numeric prefix after white space, else 0."""
    m = _ATOF_PREFIX.match(text.lstrip(_C_SPACE))
    if not m:
        return 0.0
    s = m.group(0)
    if _HEX.fullmatch(s):
        return _hex_float(s)
    return float(s)


def c_atol(text: str) -> int:
    """What C's ``atol`` reads: the longest integer prefix after white space, else 0."""
    m = _INT.match(text.lstrip(_C_SPACE))
    return int(m.group(0)) if m else 0


def _strict_float(text: str) -> float | None:
    s = text.strip(_C_SPACE)
    if _DECIMAL.fullmatch(s):
        return float(s)
    if _HEX.fullmatch(s):
        return _hex_float(s)
    return None


def number(el: Element, name: str) -> float:
    """The attribute `name` of `el` as a number, as YASim's ``atof`` reads a well-formed one.

    Raises :class:`~flightjax.InputError` naming the file, line, element and attribute for
    anything else: no number at all (YASim reads 0), a number followed by other characters
    (YASim reads the prefix and ignores the rest), inf and NaN, and a value beyond float32
    (YASim computes in float32).
    """
    text = el.attributes[name]
    value = _strict_float(text)
    if value is None:
        raise InputError(f"{el.where()} {name}: must be a number, got {text!r} (YASim's "
                         f"atof would read {c_atof(text)!r})")
    if not math.isfinite(value) or abs(value) > 3.4028234663852886e38:
        raise InputError(f"{el.where()} {name}: {text!r} is beyond the float32 range "
                         "YASim computes in")
    return value


def integer(el: Element, name: str) -> int:
    """The attribute as an integer (YASim's ``atol``); an integral number such as ``"2.0"``
    is accepted. Raises :class:`~flightjax.InputError` for anything else."""
    text = el.attributes[name]
    s = text.strip(_C_SPACE)
    if _INT.fullmatch(s):
        return int(s)
    value = _strict_float(s)
    if value is not None and value.is_integer() and abs(value) < 2**53:
        return int(value)
    raise InputError(f"{el.where()} {name}: must be an integer, got {text!r} (YASim's atol "
                     f"would read {c_atol(text)})")


def boolean(el: Element, name: str) -> bool:
    """A YASim boolean: ``"true"``, or an integer (true when nonzero); ``"false"`` is
    accepted (YASim reads it as 0). Raises :class:`~flightjax.InputError` for anything else
    (``"yes"`` or ``"True"``, which YASim reads as false)."""
    text = el.attributes[name]
    if text == "true":  # YASim compares the exact string
        return True
    s = text.strip(_C_SPACE)
    if s == "false":
        return False
    if _INT.fullmatch(s):
        return int(s) != 0
    raise InputError(f"{el.where()} {name}: must be true, false or an integer, got {text!r} "
                     f"(YASim would read it as {c_atol(text) != 0})")
