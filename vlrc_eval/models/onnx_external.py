"""Which external-data files an ONNX model's tensors live in, read without importing onnx.

``import onnx`` costs about a second in every process, and the toolkit needs the model proto
for one thing only: the ``location`` of tensors stored outside the ``.onnx`` file (their bytes
enter the output cache's key, docs/design.md section 4). This walks the protobuf wire format
(varints and length-delimited fields, https://protobuf.dev/programming-guides/encoding/) of the
memory-mapped file, descending only into the messages that can hold tensors, and skipping every
other field by its length (weights stored inline are never read):

- ModelProto.graph (7), ModelProto.functions (25) -> FunctionProto.node (7);
- GraphProto.initializer (5), .sparse_initializer (15) -> SparseTensorProto.values (1) and
  .indices (2), GraphProto.node (1) -> NodeProto.attribute (5) -> AttributeProto.t (5),
  .tensors (10), .g (6), .graphs (11), .sparse_tensor (22), .sparse_tensors (23);
- TensorProto.data_location (14) == EXTERNAL (1) and TensorProto.external_data (13) ->
  StringStringEntryProto key (1) / value (2): the ``location`` entry.

The field numbers are onnx.proto3's; tests/test_onnx_external.py checks them against onnx's
own descriptors and the result against ``onnx.external_data_helper`` on models it writes.
"""
from __future__ import annotations

import mmap
from pathlib import Path

_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5

MODEL_GRAPH, MODEL_FUNCTIONS = 7, 25
FUNCTION_NODE = 7
GRAPH_NODE, GRAPH_INITIALIZER, GRAPH_SPARSE_INITIALIZER = 1, 5, 15
NODE_ATTRIBUTE = 5
ATTR_T, ATTR_G, ATTR_TENSORS, ATTR_GRAPHS, ATTR_SPARSE_TENSOR, ATTR_SPARSE_TENSORS = (
    5, 6, 10, 11, 22, 23)
SPARSE_VALUES, SPARSE_INDICES = 1, 2
TENSOR_EXTERNAL_DATA, TENSOR_DATA_LOCATION = 13, 14
ENTRY_KEY, ENTRY_VALUE = 1, 2
EXTERNAL = 1


class MalformedProto(ValueError):
    """The bytes are not a protobuf message of the expected shape."""


def _varint(buf, pos: int, end: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= end or shift > 63:
            raise MalformedProto("truncated varint")
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, pos
        shift += 7


def _fields(buf, start: int, end: int):
    """(field number, wire type, value or (start, end) of a length-delimited field)."""
    pos = start
    while pos < end:
        tag, pos = _varint(buf, pos, end)
        number, wire = tag >> 3, tag & 7
        if wire == _VARINT:
            value, pos = _varint(buf, pos, end)
            yield number, wire, value
        elif wire == _LEN:
            length, pos = _varint(buf, pos, end)
            if pos + length > end:
                raise MalformedProto("field runs past its message")
            yield number, wire, (pos, pos + length)
            pos += length
        elif wire == _I64:
            pos += 8
        elif wire == _I32:
            pos += 4
        else:
            raise MalformedProto(f"wire type {wire}")
        if pos > end:
            raise MalformedProto("field runs past its message")


def _tensor(buf, span, out: set) -> None:
    external, locations = False, []
    for number, wire, value in _fields(buf, *span):
        if number == TENSOR_DATA_LOCATION and wire == _VARINT:
            external = value == EXTERNAL
        elif number == TENSOR_EXTERNAL_DATA and wire == _LEN:
            key = val = None
            for n, w, v in _fields(buf, *value):
                if w == _LEN and n in (ENTRY_KEY, ENTRY_VALUE):
                    text = bytes(buf[v[0]:v[1]]).decode("utf-8")
                    key, val = (text, val) if n == ENTRY_KEY else (key, text)
            if key == "location" and val is not None:
                locations.append(val)
    if external:
        out.update(locations)


def _sparse(buf, span, out: set) -> None:
    for number, wire, value in _fields(buf, *span):
        if wire == _LEN and number in (SPARSE_VALUES, SPARSE_INDICES):
            _tensor(buf, value, out)


def _node(buf, span, out: set) -> None:
    for number, wire, value in _fields(buf, *span):
        if number != NODE_ATTRIBUTE or wire != _LEN:
            continue
        for n, w, v in _fields(buf, *value):
            if w != _LEN:
                continue
            if n in (ATTR_T, ATTR_TENSORS):
                _tensor(buf, v, out)
            elif n in (ATTR_G, ATTR_GRAPHS):
                _graph(buf, v, out)
            elif n in (ATTR_SPARSE_TENSOR, ATTR_SPARSE_TENSORS):
                _sparse(buf, v, out)


def _graph(buf, span, out: set) -> None:
    for number, wire, value in _fields(buf, *span):
        if wire != _LEN:
            continue
        if number == GRAPH_INITIALIZER:
            _tensor(buf, value, out)
        elif number == GRAPH_SPARSE_INITIALIZER:
            _sparse(buf, value, out)
        elif number == GRAPH_NODE:
            _node(buf, value, out)


def external_data_locations(path: str | Path) -> set[str]:
    """The ``location`` of every tensor of the model at ``path`` whose data lies outside it
    (relative to the model's folder). Raises MalformedProto when the file is not an ONNX
    model (the caller lets the session report it)."""
    with open(path, "rb") as handle:
        size = handle.seek(0, 2)
        if size == 0:
            raise MalformedProto("empty file")
        with mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            out: set = set()
            try:
                for number, wire, value in _fields(buf, 0, size):
                    if wire != _LEN:
                        continue
                    if number == MODEL_GRAPH:
                        _graph(buf, value, out)
                    elif number == MODEL_FUNCTIONS:
                        for n, w, v in _fields(buf, *value):
                            if n == FUNCTION_NODE and w == _LEN:
                                _node(buf, v, out)
            except (UnicodeDecodeError, IndexError) as exc:
                raise MalformedProto(str(exc)) from None
            return out
