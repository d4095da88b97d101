"""An exact rewrite of the exported GateNet graph that onnxruntime runs faster on a CPU.

The decoder's `lateral` step is a 3x3 convolution of a nearest-neighbour 2x upsampling. Each
output pixel of that sees only 2x2 distinct input pixels, so the pair is one transposed
convolution (4x4 kernel, stride 2, padding 1) of the low-resolution input whose taps are sums
of the 3x3 kernel's: 16 instead of 36 multiply-adds per input pixel and output channel, and no
upsampled tensor. The same function up to float rounding (export's parity check measures it).
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper

# For output phase a (row 2i + a), the 3x3 kernel rows that read low-resolution row i - 1 + a + r, r = 0, 1.
_ROWS = {0: ((0,), (1, 2)), 1: ((0, 1), (2,))}
# Where tap r of phase a sits in the 4-tap transposed kernel (stride 2, padding 1): 3 - a - 2r.
_TAP = {(a, r): 3 - a - 2 * r for a in (0, 1) for r in (0, 1)}


def transposed_kernel(w: np.ndarray) -> np.ndarray:
    """(C_out, C_in, 3, 3) of conv3x3(up2(x)) to the (C_in, C_out, 4, 4) ConvTranspose kernel."""
    c_out, c_in = w.shape[:2]
    k = np.zeros((c_in, c_out, 4, 4), dtype=np.float64)
    w64 = w.astype(np.float64)
    for a in (0, 1):
        for b in (0, 1):
            for r, rows in enumerate(_ROWS[a]):
                for s, cols in enumerate(_ROWS[b]):
                    k[:, :, _TAP[(a, r)], _TAP[(b, s)]] = w64[:, :, list(rows)][:, :, :, list(cols)].sum(axis=(2, 3)).T
    return k.astype(np.float32)


def _attrs(node: onnx.NodeProto) -> dict:
    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def _upsamples_by_two(node: onnx.NodeProto, consts: dict[str, np.ndarray]) -> bool:
    a = _attrs(node)
    if a.get("mode", b"nearest") != b"nearest" or a.get("coordinate_transformation_mode") != b"asymmetric" or a.get("nearest_mode", b"round_prefer_floor") != b"floor":
        return False
    scales = consts.get(node.input[2]) if len(node.input) > 2 else None
    return scales is not None and scales.tolist() == [1.0, 1.0, 2.0, 2.0]


def fold_upsampling_convs(proto: onnx.ModelProto) -> int:
    """Rewrites every Resize(nearest, x2) -> Conv(3x3, pad 1, stride 1) pair whose upsampled
    tensor feeds nothing else into one ConvTranspose, in place; returns how many."""
    g = proto.graph
    consts = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    for node in g.node:
        if node.op_type == "Constant":
            consts[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
    readers: dict[str, list[onnx.NodeProto]] = {}
    for node in g.node:
        for name in node.input:
            readers.setdefault(name, []).append(node)
    replace: dict[str, onnx.NodeProto] = {}
    gone: set[str] = set()
    for node in g.node:
        if node.op_type != "Resize" or not _upsamples_by_two(node, consts):
            continue
        users = readers.get(node.output[0], [])
        if len(users) != 1 or users[0].op_type != "Conv" or users[0].input[0] != node.output[0]:
            continue
        conv = users[0]
        a = _attrs(conv)
        if (a.get("kernel_shape") != [3, 3] or a.get("pads") != [1, 1, 1, 1] or a.get("strides", [1, 1]) != [1, 1]
                or a.get("dilations", [1, 1]) != [1, 1] or a.get("group", 1) != 1 or conv.input[1] not in consts):
            continue
        kernel = f"{conv.input[1]}.folded"
        g.initializer.append(numpy_helper.from_array(transposed_kernel(consts[conv.input[1]]), kernel))
        inputs = [node.input[0], kernel] + list(conv.input[2:])
        replace[conv.name] = helper.make_node("ConvTranspose", inputs, list(conv.output), name=conv.name + ".folded",
                                              kernel_shape=[4, 4], strides=[2, 2], pads=[1, 1, 1, 1])
        gone.add(node.name)
    if not replace:
        return 0
    nodes = [replace.get(n.name, n) for n in g.node if n.name not in gone]
    del g.node[:]
    g.node.extend(nodes)
    used = {i for n in g.node for i in n.input}
    keep = [i for i in g.initializer if i.name in used]
    del g.initializer[:]
    g.initializer.extend(keep)
    kept_nodes = [n for n in g.node if n.op_type != "Constant" or n.output[0] in used or n.output[0] in {o.name for o in g.output}]
    del g.node[:]
    g.node.extend(kept_nodes)
    return len(replace)
