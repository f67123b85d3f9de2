"""A small glTF 2.0 writer on pygltflib for the characters the tests and the benchmark make:
numpy arrays in, a ``.glb`` / ``.gltf`` (+ ``.bin``) / ``.vrm`` file out."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pygltflib as g
from PIL import Image


class GltfBuilder:
    """Collects nodes, meshes, skins, accessors and images, then :meth:`save`."""

    def __init__(self) -> None:
        self.g = g
        self.doc = g.GLTF2(asset=g.Asset(version="2.0", generator="b2f test character"))
        self.blob = bytearray()

    def _view(self, data: bytes, target: int | None = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        self.doc.bufferViews.append(self.g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data), target=target))
        self.blob.extend(data)
        return len(self.doc.bufferViews) - 1

    def accessor(self, array: np.ndarray, kind: str, indices: bool = False, bounds: bool = False) -> int:
        """Add ``array`` (``(N,)`` or ``(N, C)``) as an accessor of ``kind`` (``SCALAR``, ``VEC3``, ...)."""
        a = np.ascontiguousarray(array)
        ctype = {np.dtype(np.float32): 5126, np.dtype(np.uint32): 5125, np.dtype(np.uint16): 5123,
                 np.dtype(np.uint8): 5121}[a.dtype]
        view = self._view(a.tobytes(), 34963 if indices else (34962 if kind != "MAT4" else None))
        acc = self.g.Accessor(bufferView=view, componentType=ctype, count=len(a), type=kind)
        if bounds:
            acc.min, acc.max = a.min(axis=0).tolist(), a.max(axis=0).tolist()
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    def node(self, **kwargs) -> int:
        self.doc.nodes.append(self.g.Node(**kwargs))
        return len(self.doc.nodes) - 1

    def png_texture(self, rgba: np.ndarray, mime: str = "image/png") -> int:
        """Add an ``(H, W, 4)`` uint8 image as a texture; returns the texture index."""
        buf = io.BytesIO()
        Image.fromarray(rgba, "RGBA").save(buf, format="PNG")
        self.doc.images.append(self.g.Image(bufferView=self._view(buf.getvalue()), mimeType=mime))
        if not self.doc.samplers:
            self.doc.samplers.append(self.g.Sampler(magFilter=9729, minFilter=9729))
        self.doc.textures.append(self.g.Texture(source=len(self.doc.images) - 1, sampler=0))
        return len(self.doc.textures) - 1

    def material(self, texture: int | None = None, color=(1.0, 1.0, 1.0, 1.0), double_sided: bool = False) -> int:
        pbr = self.g.PbrMetallicRoughness(baseColorFactor=list(color), metallicFactor=0.0, roughnessFactor=0.9)
        if texture is not None:
            pbr.baseColorTexture = self.g.TextureInfo(index=texture)
        self.doc.materials.append(self.g.Material(pbrMetallicRoughness=pbr, doubleSided=double_sided))
        return len(self.doc.materials) - 1

    def save(self, path: str | Path) -> Path:
        """Write ``.glb`` / ``.vrm`` (binary) or ``.gltf`` (JSON + ``<name>.bin`` beside it)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        while len(self.blob) % 4:
            self.blob.append(0)
        blob = bytes(self.blob)
        if path.suffix.lower() == ".gltf":
            bin_path = path.with_suffix(".bin")
            bin_path.write_bytes(blob)
            self.doc.buffers = [self.g.Buffer(byteLength=len(blob), uri=bin_path.name)]
            self.doc.save_json(str(path))
        else:
            self.doc.buffers = [self.g.Buffer(byteLength=len(blob))]
            self.doc.set_binary_blob(blob)
            self.doc.save_binary(str(path))
        return path
