"""Reading a glTF 2.0 file (``.glb`` or ``.gltf``) with pygltflib: accessors as numpy arrays,
node rest matrices, images, and the refusals of what this reader cannot use (Draco / meshopt
compression, KTX2 textures), each a one-line ``ValueError`` naming the file and how to fix it.
"""

from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import numpy as np
import pygltflib
from PIL import Image

#: glTF componentType -> numpy dtype
_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}

#: extension -> what to do instead
_UNSUPPORTED = {
    "KHR_draco_mesh_compression": "Draco-compressed meshes are not supported: re-export without compression "
                                  "(Blender glTF exporter: untick Compression; gltf-transform: 'gltf-transform copy')",
    "EXT_meshopt_compression": "meshopt-compressed buffers are not supported: re-export without compression "
                               "(gltfpack without -c, or 'gltf-transform copy')",
    "KHR_meshopt_compression": "meshopt-compressed buffers are not supported: re-export without compression "
                               "(gltfpack without -c, or 'gltf-transform copy')",
    "KHR_texture_basisu": "KTX2/Basis textures are not supported: re-export with PNG or JPEG textures "
                          "(Blender glTF exporter: Images = Automatic/PNG/JPEG)",
}


class GltfFile:
    """An opened glTF 2.0 document and its binary buffers.

    Attributes
    ----------
    path : the file.
    doc : the ``pygltflib.GLTF2`` document.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: character file not found")
        head = path.read_bytes()[:4096]
        suffix = path.suffix.lower()
        if head[:4] == b"glTF":
            loader = pygltflib.GLTF2().load_binary
        elif suffix in (".gltf", ".json") and head.lstrip()[:1] == b"{":
            loader = pygltflib.GLTF2().load_json
        else:
            raise ValueError(f"{path}: not a glTF 2.0 file (no GLB header 'glTF' and not glTF JSON); "
                             "export the character as .glb, .gltf or .vrm")
        try:
            self.doc = loader(str(path))
        except Exception as exc:  # pygltflib raises assorted errors on damaged files
            raise ValueError(f"{path}: unreadable glTF ({type(exc).__name__}: {exc})") from None
        if self.doc is None or self.doc.asset is None:
            raise ValueError(f"{path}: not a glTF 2.0 file (no 'asset')")
        version = str(self.doc.asset.version or "")
        if not version.startswith("2"):
            raise ValueError(f"{path}: glTF version {version or '?'} is not 2.x; re-export as glTF 2.0")
        used = set(self.doc.extensionsUsed or []) | set(self.doc.extensionsRequired or [])
        for ext in sorted(used):
            if ext in _UNSUPPORTED:
                raise ValueError(f"{path}: {_UNSUPPORTED[ext]}")
        for image in self.doc.images or []:
            if (image.mimeType or "").lower() == "image/ktx2" or (image.uri or "").lower().endswith(".ktx2"):
                raise ValueError(f"{path}: {_UNSUPPORTED['KHR_texture_basisu']}")
        self._buffers: dict[int, bytes] = {}
        self.extensions: dict = dict(self.doc.extensions or {})

    # --- raw data -------------------------------------------------------------------------
    def _buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            buf = self.doc.buffers[index]
            uri = buf.uri
            if uri is None or uri == "":
                data = self.doc.binary_blob()
                if data is None:
                    raise ValueError(f"{self.path}: buffer {index} has no data (no GLB binary chunk)")
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                file = self.path.parent / uri
                if not file.is_file():
                    raise FileNotFoundError(f"{self.path}: buffer file {uri} not found beside it")
                data = file.read_bytes()
            self._buffers[index] = bytes(data)
        return self._buffers[index]

    def _view_bytes(self, view_index: int) -> tuple[bytes, int, int | None]:
        view = self.doc.bufferViews[view_index]
        return self._buffer(view.buffer), int(view.byteOffset or 0), view.byteStride

    def accessor(self, index: int) -> np.ndarray:
        """Accessor ``index`` as a ``(count, width)`` array (normalized integers as float32 in
        [0, 1] / [-1, 1]; sparse accessors applied)."""
        acc = self.doc.accessors[index]
        dtype = np.dtype(_COMPONENT[acc.componentType]).newbyteorder("<")
        width = _WIDTH[acc.type]
        count = int(acc.count)
        if acc.bufferView is None:
            out = np.zeros((count, width), dtype=dtype)
        else:
            data, offset, stride = self._view_bytes(acc.bufferView)
            offset += int(acc.byteOffset or 0)
            stride = stride or dtype.itemsize * width
            need = offset + stride * (count - 1) + dtype.itemsize * width if count else offset
            if need > len(data):
                raise ValueError(f"{self.path}: accessor {index} runs past the end of its buffer")
            out = np.ndarray((count, width), dtype=dtype, buffer=data, offset=offset,
                             strides=(stride, dtype.itemsize)).copy()
        if acc.sparse is not None and acc.sparse.count:
            sp = acc.sparse
            idt = np.dtype(_COMPONENT[sp.indices.componentType]).newbyteorder("<")
            data, off, _ = self._view_bytes(sp.indices.bufferView)
            idx = np.frombuffer(data, idt, sp.count, off + int(sp.indices.byteOffset or 0)).astype(np.int64)
            data, off, _ = self._view_bytes(sp.values.bufferView)
            vals = np.frombuffer(data, dtype, sp.count * width, off + int(sp.values.byteOffset or 0))
            out = out.copy()
            out[idx] = vals.reshape(-1, width)
        if acc.normalized and dtype.kind in "iu":
            info = np.iinfo(dtype)
            out = np.maximum(out.astype(np.float32) / info.max, -1.0)
        return out

    def image(self, index: int):
        """Image ``index`` as an RGBA ``PIL.Image`` (or ``None`` if it cannot be decoded)."""
        img = self.doc.images[index]
        if img.bufferView is not None:
            data, offset, _ = self._view_bytes(img.bufferView)
            length = int(self.doc.bufferViews[img.bufferView].byteLength)
            raw = data[offset : offset + length]
        elif img.uri and img.uri.startswith("data:"):
            raw = base64.b64decode(img.uri.split(",", 1)[1])
        elif img.uri:
            file = self.path.parent / img.uri
            if not file.is_file():
                raise FileNotFoundError(f"{self.path}: texture file {img.uri} not found beside it")
            raw = file.read_bytes()
        else:
            return None
        try:
            return Image.open(io.BytesIO(raw)).convert("RGBA")
        except Exception as exc:  # PIL raises many types on a bad image
            raise ValueError(f"{self.path}: texture image {index} cannot be decoded ({exc})") from None

    # --- nodes ----------------------------------------------------------------------------
    def node_parents(self) -> np.ndarray:
        """``(N,)`` parent node index per node (-1 for roots)."""
        parents = np.full(len(self.doc.nodes), -1, dtype=np.int64)
        for i, node in enumerate(self.doc.nodes):
            for c in node.children or []:
                parents[c] = i
        return parents

    def node_world(self) -> np.ndarray:
        """``(N, 4, 4)`` world matrices of the nodes' default (rest) transforms."""
        nodes = self.doc.nodes
        local = np.stack([_local_matrix(n) for n in nodes]) if nodes else np.zeros((0, 4, 4))
        parents = self.node_parents()
        world = np.full_like(local, np.nan)

        def resolve(i: int) -> np.ndarray:
            chain = []
            while i >= 0 and np.isnan(world[i, 0, 0]):
                chain.append(i)
                i = parents[i]
                if len(chain) > len(nodes):
                    raise ValueError(f"{self.path}: the node hierarchy has a cycle")
            base = np.eye(4) if i < 0 else world[i]
            for k in reversed(chain):
                base = base @ local[k]
                world[k] = base
            return base

        for i in range(len(nodes)):
            resolve(i)
        return world

    def json_extras(self, obj) -> dict:
        """``obj.extras`` as a dict (pygltflib keeps it as given)."""
        extras = getattr(obj, "extras", None)
        if isinstance(extras, str):
            try:
                extras = json.loads(extras)
            except json.JSONDecodeError:
                return {}
        return extras if isinstance(extras, dict) else {}


def _local_matrix(node) -> np.ndarray:
    if node.matrix is not None and len(node.matrix) == 16:
        return np.asarray(node.matrix, dtype=np.float64).reshape(4, 4).T  # column-major
    m = np.eye(4)
    if node.scale is not None:
        m = m @ np.diag([*node.scale, 1.0])
    if node.rotation is not None:
        r = np.eye(4)
        r[:3, :3] = quat_to_matrix(np.asarray(node.rotation, dtype=np.float64))
        m = r @ m
    if node.translation is not None:
        t = np.eye(4)
        t[:3, 3] = node.translation
        m = t @ m
    return m


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """glTF quaternion ``(x, y, z, w)`` -> ``(3, 3)`` rotation matrix."""
    x, y, z, w = q / max(np.linalg.norm(q), 1e-12)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])
