"""ONNX Runtime backend for the causal per-frame step (``causal_window > 0``): one ``run`` call per frame.

The same computation as :class:`b2f.model.stepper.CausalStepper` (whose folded weights it
reuses), written as an ONNX graph with ``onnx.helper`` and run by ONNX Runtime on the CPU
through I/O binding: inputs and outputs are preallocated numpy arrays, the ring caches are bound
once and updated in place after each call. Per attention layer the graph attends over the cache
(stale slot masked) plus the new frame's key/value, so no cache is copied inside the graph.

Needs the optional packages ``onnx`` (to build the graph) and ``onnxruntime`` (to run it).
"""

from __future__ import annotations

import numpy as np
import torch

from b2f.model import B2F
from b2f.model.stepper import CausalStepper, _Attn

OPSET = 17


def _import():
    try:
        import onnx  # optional [streaming] extra, imported on use
        import onnxruntime  # optional [streaming] extra, imported on use
    except ImportError as exc:
        raise ImportError(f"the onnx backend needs the packages onnx and onnxruntime ({exc})") from None
    return onnx, onnxruntime


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().astype(np.float32)


class _Graph:
    """Accumulates nodes and initialisers; names are generated."""

    def __init__(self, onnx) -> None:
        self.onnx, self.h = onnx, onnx.helper
        self.nodes, self.inits, self.n = [], [], 0

    def const(self, value: np.ndarray | torch.Tensor, dtype=np.float32) -> str:
        arr = _np(value) if isinstance(value, torch.Tensor) else np.asarray(value, dtype)
        name = f"c{len(self.inits)}"
        self.inits.append(self.onnx.numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    def op(self, kind: str, *inputs: str, n_out: int = 1, **attrs) -> str | list[str]:
        self.n += 1
        outs = [f"{kind.lower()}{self.n}_{i}" for i in range(n_out)]
        self.nodes.append(self.h.make_node(kind, list(inputs), outs, **attrs))
        return outs[0] if n_out == 1 else outs

    def linear(self, x: str, w: torch.Tensor, b: torch.Tensor, scale: float = 1.0) -> str:
        """``x (1, in) -> (1, out)``: Gemm with the weight ``(out, in)`` transposed."""
        return self.op("Gemm", x, self.const(w * scale), self.const(b * scale), transB=1)

    def layer_norm(self, x: str, norm: torch.nn.LayerNorm) -> str:
        return self.op("LayerNormalization", x, self.const(norm.weight), self.const(norm.bias),
                       axis=-1, epsilon=float(norm.eps))

    def shape(self, *dims: int) -> str:
        return self.const(np.array(dims, np.int64), np.int64)


class OnnxStepper:
    """:class:`CausalStepper`'s contract (``step(frame) -> face``, ``reset()``) on ONNX Runtime.

    Parameters
    ----------
    model : a causal :class:`B2F` (``cfg.causal_window > 0``), on the CPU.
    style_embedding : (D*K,) or (1, D*K) style code.
    threads : ONNX Runtime intra-op threads for this session (its own pool; torch's setting is
        not touched).
    """

    def __init__(self, model: B2F, style_embedding: torch.Tensor, threads: int = 1) -> None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        onnx, ort = _import()
        ref = CausalStepper(model, style_embedding)  # validates, folds the weights
        self.cfg, self.window = ref.cfg, ref.window
        self._inputs: dict[str, np.ndarray] = {}
        self._outputs: dict[str, np.ndarray] = {}
        self._caches: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (keys^T, values, new kv)
        with torch.no_grad():
            g = _Graph(onnx)
            face = self._graph(g, ref)
        w = self.window
        vi = onnx.helper.make_tensor_value_info
        inputs = [vi(n, onnx.TensorProto.FLOAT, list(a.shape)) for n, a in self._inputs.items()]
        outputs = [vi(face, onnx.TensorProto.FLOAT, [1, self.cfg.face_dim])]
        outputs += [vi(n, onnx.TensorProto.FLOAT, list(a.shape)) for n, a in self._outputs.items()]
        graph = onnx.helper.make_graph(g.nodes, "b2f_causal_step", inputs, outputs, g.inits)
        proto = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", OPSET)],
                                       producer_name="b2f")
        proto.ir_version = 8
        onnx.checker.check_model(proto)
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.session = ort.InferenceSession(proto.SerializeToString(), so, providers=["CPUExecutionProvider"])
        self.face = np.zeros((1, self.cfg.face_dim), np.float32)
        self._bind = self.session.io_binding()
        for name, arr in self._inputs.items():
            self._bind.bind_cpu_input(name, arr)
        for name, arr in ((face, self.face), *self._outputs.items()):
            self._bind.bind_output(name, "cpu", 0, np.float32, list(arr.shape), arr.ctypes.data)
        # bias tables [warm][slot] over (cache slots..., new frame), (H, 1, W + 1)
        self._tables = {name: self._extend(table, w) for name, table in
                        (("enc_bias", ref.enc_bias), ("dec_bias", ref.dec_bias), ("cross_bias", ref.cross_bias))}
        self.reset()

    @staticmethod
    def _extend(table: list[list[torch.Tensor]], w: int) -> np.ndarray:
        """CausalStepper's per-slot biases (slot s = the new frame) -> ``(2, W, H, 1, W + 1)``:
        the cache's slot s still holds the frame leaving the window (masked), the new frame is
        appended last with its own (age 0) bias."""
        out = np.stack([np.stack([_np(b) for b in row]) for row in table])  # (2, W, H, 1, W)
        new = out[:, np.arange(w), :, :, np.arange(w)].transpose(1, 0, 2, 3)  # (2, W, H, 1)
        out[:, np.arange(w), :, :, np.arange(w)] = -np.inf
        return np.concatenate([out, new[..., None]], axis=-1).astype(np.float32)

    def _input(self, name: str, shape: tuple[int, ...]) -> str:
        self._inputs[name] = np.zeros(shape, np.float32)
        return name

    def _attend(self, g: _Graph, a: _Attn, q_in: str, kv_in: str | None, bias: str, tag: str) -> str:
        h, hd, w = a.keys_t.shape
        e = h * hd
        scale = float(a.scale)
        if kv_in is None:  # packed q | k | v
            q = g.linear(q_in, a.w_in[:e], a.b_in[:e], scale)
            kv = g.linear(q_in, a.w_in[e:], a.b_in[e:])
        else:
            q = g.linear(q_in, a.w_in, a.b_in, scale)
            kv = g.linear(kv_in, a.w_kv, a.b_kv)
        out_name = f"{tag}_kv"
        self._outputs[out_name] = np.zeros((1, 2 * e), np.float32)
        g.nodes.append(g.h.make_node("Identity", [kv], [out_name]))
        k_new, v_new = g.op("Split", kv, g.const(np.array([e, e], np.int64), np.int64), n_out=2, axis=1)
        keys_t = self._input(f"{tag}_keys_t", (h, hd, w))
        values = self._input(f"{tag}_values", (h, w, hd))
        self._caches.append((self._inputs[keys_t], self._inputs[values], self._outputs[out_name]))
        keys = g.op("Concat", keys_t, g.op("Reshape", k_new, g.shape(h, hd, 1)), axis=2)  # (H, hd, W+1)
        vals = g.op("Concat", values, g.op("Reshape", v_new, g.shape(h, 1, hd)), axis=1)  # (H, W+1, hd)
        scores = g.op("Add", g.op("MatMul", g.op("Reshape", q, g.shape(h, 1, hd)), keys), bias)
        mixed = g.op("MatMul", g.op("Softmax", scores, axis=-1), vals)  # (H, 1, hd)
        return g.linear(g.op("Reshape", mixed, g.shape(1, e)), a.w_o, a.b_o)

    def _graph(self, g: _Graph, st: CausalStepper) -> str:
        cfg, w = self.cfg, self.window
        frame = self._input("frame", (1, cfg.body_dim))
        enc_bias = self._input("enc_bias", (cfg.content_heads, 1, w + 1))
        dec_bias = self._input("dec_bias", (cfg.decoder_heads, 1, w + 1))
        cross_bias = self._input("cross_bias", (cfg.decoder_heads, 1, w + 1))
        h = g.op("Div", g.op("Sub", frame, g.const(st.body_mean)), g.const(st.body_std))
        if st.z_limit > 0:
            h = g.op("Clip", h, g.const(np.float32(-st.z_limit)), g.const(np.float32(st.z_limit)))
        if st.in_proj is not None:
            h = g.linear(h, *st.in_proj)
        inv_sqrt2, half, one = g.const(np.float32(0.7071067811865476)), g.const(np.float32(0.5)), g.const(np.float32(1.0))
        for i, (layer, a) in enumerate(zip(st.enc_layers, st.enc_attn, strict=True)):
            h = g.layer_norm(g.op("Add", h, self._attend(g, a, h, None, enc_bias, f"enc{i}")), layer.norm1)
            f = g.linear(h, layer.linear1.weight, layer.linear1.bias)
            gelu = g.op("Mul", g.op("Mul", f, g.op("Add", g.op("Erf", g.op("Mul", f, inv_sqrt2)), one)), half)
            h = g.layer_norm(g.op("Add", h, g.linear(gelu, layer.linear2.weight, layer.linear2.bias)), layer.norm2)
        c = g.linear(h, *st.out_proj)
        norm = g.op("Max", g.op("ReduceL2", c, axes=[1], keepdims=1), g.const(np.float32(1e-12)))
        c = g.op("Div", c, norm)  # (1, C), unit length
        x = g.op("Concat", g.const(st.style[None]), c, axis=1)  # decoder input [style, content]
        for i, (layer, sa, ca) in enumerate(zip(st.dec_layers, st.dec_self, st.dec_cross, strict=True)):
            y = self._attend(g, sa, c if i == 0 else x, None, dec_bias, f"dself{i}")
            x = g.layer_norm(g.op("Add", x, y), layer.norm1)
            x = g.layer_norm(g.op("Add", x, self._attend(g, ca, x, c, cross_bias, f"dcross{i}")), layer.norm2)
            f = g.op("Relu", g.linear(x, layer.linear1.weight, layer.linear1.bias))
            x = g.layer_norm(g.op("Add", x, g.linear(f, layer.linear2.weight, layer.linear2.bias)), layer.norm3)
        y = g.linear(x, *st.head)
        return g.op("Add", g.op("Mul", y, g.const(st.face_std)), g.const(st.face_mean))

    def reset(self) -> None:
        """Forget the stream (the next frame is frame 0)."""
        self.t = 0
        for keys_t, values, _ in self._caches:
            keys_t[...] = 0
            values[...] = 0

    def step(self, frame: torch.Tensor | np.ndarray) -> np.ndarray:
        """Body feature frame ``(body_dim,)`` -> face frame ``(53,)`` (a buffer overwritten by
        the next step)."""
        slot, warm = self.t % self.window, int(self.t < self.window)
        self._inputs["frame"][0] = np.asarray(frame, np.float32)
        for name, table in self._tables.items():
            self._inputs[name][...] = table[warm, slot]
        self.session.run_with_iobinding(self._bind)
        for keys_t, values, kv in self._caches:
            h, hd, _ = keys_t.shape
            k, v = kv.reshape(2, h, hd)
            keys_t[:, :, slot] = k
            values[:, slot] = v
        self.t += 1
        return self.face[0]
