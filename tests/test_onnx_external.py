"""models.onnx_external: the external-data locations of an ONNX model, read from the protobuf
wire format without importing onnx, equal onnx's own reading (onnx imported here as the test's
reference only)."""
from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
from onnx import TensorProto, helper, numpy_helper  # noqa: E402
from onnx.external_data_helper import (convert_model_to_external_data,  # noqa: E402
                                       uses_external_data)

from vlrc_eval.models import onnx_external as ox  # noqa: E402


def test_field_numbers_are_onnx_protos():
    f = lambda message, name: message.DESCRIPTOR.fields_by_name[name].number  # noqa: E731
    assert (ox.MODEL_GRAPH, ox.MODEL_FUNCTIONS) == (f(onnx.ModelProto, "graph"),
                                                    f(onnx.ModelProto, "functions"))
    assert ox.FUNCTION_NODE == f(onnx.FunctionProto, "node")
    assert (ox.GRAPH_NODE, ox.GRAPH_INITIALIZER, ox.GRAPH_SPARSE_INITIALIZER) == (
        f(onnx.GraphProto, "node"), f(onnx.GraphProto, "initializer"),
        f(onnx.GraphProto, "sparse_initializer"))
    assert ox.NODE_ATTRIBUTE == f(onnx.NodeProto, "attribute")
    a = onnx.AttributeProto
    assert (ox.ATTR_T, ox.ATTR_G, ox.ATTR_TENSORS, ox.ATTR_GRAPHS, ox.ATTR_SPARSE_TENSOR,
            ox.ATTR_SPARSE_TENSORS) == (f(a, "t"), f(a, "g"), f(a, "tensors"), f(a, "graphs"),
                                        f(a, "sparse_tensor"), f(a, "sparse_tensors"))
    assert (ox.SPARSE_VALUES, ox.SPARSE_INDICES) == (f(onnx.SparseTensorProto, "values"),
                                                     f(onnx.SparseTensorProto, "indices"))
    assert (ox.TENSOR_EXTERNAL_DATA, ox.TENSOR_DATA_LOCATION) == (
        f(TensorProto, "external_data"), f(TensorProto, "data_location"))
    assert (ox.ENTRY_KEY, ox.ENTRY_VALUE) == (f(onnx.StringStringEntryProto, "key"),
                                              f(onnx.StringStringEntryProto, "value"))
    assert ox.EXTERNAL == TensorProto.EXTERNAL


def _model(with_subgraph: bool = False):
    rng = np.random.default_rng(0)
    w1 = numpy_helper.from_array(rng.standard_normal((64, 64)).astype(np.float32), "w1")
    w2 = numpy_helper.from_array(rng.standard_normal((64, 64)).astype(np.float32), "w2")
    small = numpy_helper.from_array(np.ones(4, np.float32), "small")
    nodes = [helper.make_node("MatMul", ["x", "w1"], ["y"]),
             helper.make_node("MatMul", ["y", "w2"], ["z"])]
    if with_subgraph:  # a tensor inside an If branch: onnx can externalise it too
        branch_w = numpy_helper.from_array(rng.standard_normal((64, 64)).astype(np.float32),
                                           "bw")
        then = helper.make_graph([helper.make_node("Constant", [], ["t"], value=branch_w)],
                                 "then", [], [helper.make_tensor_value_info(
                                     "t", TensorProto.FLOAT, [64, 64])])
        nodes.append(helper.make_node("If", ["cond"], ["u"], then_branch=then,
                                      else_branch=then))
    graph = helper.make_graph(nodes, "g", [helper.make_tensor_value_info(
        "x", TensorProto.FLOAT, [1, 64])], [helper.make_tensor_value_info(
            "z", TensorProto.FLOAT, [1, 64])], initializer=[w1, w2, small])
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])


def _onnx_locations(path) -> set:
    """onnx's own reading, over every tensor of the graph and its subgraphs."""
    from onnx.external_data_helper import _get_all_tensors

    proto = onnx.load_model(str(path), load_external_data=False)
    return {e.value for t in _get_all_tensors(proto) if uses_external_data(t)
            for e in t.external_data if e.key == "location"}


def test_self_contained_model_has_none(tmp_path):
    onnx.save_model(_model(), str(tmp_path / "m.onnx"))
    assert ox.external_data_locations(tmp_path / "m.onnx") == set() == _onnx_locations(
        tmp_path / "m.onnx")


@pytest.mark.parametrize("one_file", [True, False])
@pytest.mark.parametrize("with_subgraph", [False, True])
def test_external_locations_equal_onnxs(tmp_path, one_file, with_subgraph):
    model = _model(with_subgraph)
    convert_model_to_external_data(model, all_tensors_to_one_file=one_file,
                                   location="weights.bin", size_threshold=1024)
    onnx.save_model(model, str(tmp_path / "m.onnx"))
    expected = _onnx_locations(tmp_path / "m.onnx")
    assert expected  # the big weights went out
    assert ox.external_data_locations(tmp_path / "m.onnx") == expected


@pytest.mark.parametrize("content, why", [
    (b"", "empty file"), (b"\x0a\xff\xff\xff\xff\x0f", "runs past its message"),
    (b"\x0f\x00\x00", "wire type 7"), (b"\x3a\x05\x2a\x10abc", "runs past its message")])
def test_not_a_model_is_malformed(tmp_path, content, why):
    (tmp_path / "bad.onnx").write_bytes(content)
    with pytest.raises(ox.MalformedProto, match=why):
        ox.external_data_locations(tmp_path / "bad.onnx")


def test_opening_a_dense_model_does_not_import_onnx(tmp_path):
    """The per-process cost the reader removes: DenseModel.open in a fresh interpreter leaves
    onnx unimported (its import alone measured ~1.2 s, issue 24)."""
    import subprocess
    import sys

    from _seg_scenes import make_conv_model

    make_conv_model(tmp_path / "conv.onnx")
    code = ("import sys; from vlrc_eval.models.onnx_model import DenseModel; "
            f"DenseModel.open({str(tmp_path / 'conv.onnx')!r}); "
            "sys.exit('onnx was imported' if 'onnx' in sys.modules else 0)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-1500:]
