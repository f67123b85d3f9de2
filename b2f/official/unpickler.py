"""The one restricted unpickler: the tensors of the authors' whole-module pickles, read without
running their code.

Both of the authors' releases exist as whole-module pickles: the B2F network (``model_ours.pth``,
imported by :mod:`b2f.official.weights`) and the FLAME->ARKit converter (``flame_to_arkit_official.pt`` =
their ``model_arkit.pt``, read by :mod:`b2f.arkit.converter`). Each is a zip-format
``torch.save(module)``: ``<root>/data.pkl`` pickles their ``Network`` object (for the converter
plus an AdamW optimizer, a scheduler and a NumPy random state), and ``<root>/data/<key>`` hold the
raw tensor storages. Loading it normally needs ``weights_only=False`` and the authors' classes on
``sys.path`` — i.e. executing whatever the pickle names.

Here a restricted :class:`pickle.Unpickler` resolves only a short allow-list of harmless
globals (tensor rebuilders that we implement ourselves, ``OrderedDict``, ``set``, ``dict``) and
maps every other class or function the pickle names to an inert :class:`Stub` that merely records
its arguments and state. Nothing from the authors' code, ``torch.nn``, ``torch.optim`` or NumPy is
imported or called. The module tree is then walked through the stubs' ``_modules`` /
``_parameters`` / ``_buffers`` dictionaries to rebuild the state dict under its usual key names.
"""

from __future__ import annotations

import collections
import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

_STORAGE_DTYPES: dict[str, torch.dtype] = {
    "FloatStorage": torch.float32,
    "DoubleStorage": torch.float64,
    "HalfStorage": torch.float16,
    "BFloat16Storage": torch.bfloat16,
    "LongStorage": torch.int64,
    "IntStorage": torch.int32,
    "ShortStorage": torch.int16,
    "CharStorage": torch.int8,
    "ByteStorage": torch.uint8,
    "BoolStorage": torch.bool,
}


class Stub:
    """Inert stand-in for any class or function the pickle names (records what it was given)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._stub_args = args
        self._stub_kwargs = kwargs

    def __setstate__(self, state: Any) -> None:
        if isinstance(state, tuple) and len(state) == 2 and isinstance(state[1], dict):
            state = {**(state[0] or {}), **state[1]}  # (dict, slots) form
        if isinstance(state, dict):
            self.__dict__.update(state)
        else:
            self._stub_state = state

    def __setitem__(self, key: Any, value: Any) -> None:  # dict-like objects (SETITEMS)
        self.__dict__.setdefault("_stub_items", {})[key] = value

    def append(self, value: Any) -> None:  # list-like objects (APPENDS)
        self.__dict__.setdefault("_stub_list", []).append(value)

    def extend(self, values: Any) -> None:
        self.__dict__.setdefault("_stub_list", []).extend(values)


def _stub_factory(module: str, name: str) -> type:
    return type(name, (Stub,), {"_stub_global": f"{module}.{name}"})


class _StorageType:
    def __init__(self, dtype: torch.dtype):
        self.dtype = dtype


def _rebuild_tensor(storage: torch.Tensor, offset: int, size: tuple, stride: tuple, *_: Any) -> torch.Tensor:
    """Our own ``torch._utils._rebuild_tensor_v2``: a strided view of a flat storage, copied."""
    if len(size) == 0:
        return storage[offset].clone()
    return torch.as_strided(storage, tuple(size), tuple(stride), offset).clone()


def _rebuild_parameter(data: torch.Tensor, *_: Any) -> torch.Tensor:
    return data


class _RestrictedUnpickler(pickle.Unpickler):
    _ALLOWED: dict[tuple[str, str], Any] = {
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("builtins", "set"): set,
        ("__builtin__", "set"): set,
        ("builtins", "dict"): dict,
        ("__builtin__", "dict"): dict,
        ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
        ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
        ("torch._utils", "_rebuild_parameter_with_state"): _rebuild_parameter,
    }

    def __init__(self, data: bytes, archive: zipfile.ZipFile, root: str):
        super().__init__(io.BytesIO(data))
        self._archive = archive
        self._root = root
        self._storages: dict[str, torch.Tensor] = {}

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in self._ALLOWED:
            return self._ALLOWED[(module, name)]
        if module == "torch" and name in _STORAGE_DTYPES:
            return _StorageType(_STORAGE_DTYPES[name])
        return _stub_factory(module, name)

    def persistent_load(self, pid: Any) -> torch.Tensor:
        # ('storage', storage_type, key, location, numel)
        if not (isinstance(pid, tuple) and len(pid) >= 5 and pid[0] == "storage"):
            raise pickle.UnpicklingError(f"unexpected persistent id {pid!r}")
        storage_type, key = pid[1], str(pid[2])
        if not isinstance(storage_type, _StorageType):
            raise pickle.UnpicklingError(f"unsupported storage type in persistent id {pid!r}")
        if key not in self._storages:
            raw = self._archive.read(f"{self._root}/data/{key}")
            flat = torch.frombuffer(bytearray(raw), dtype=storage_type.dtype) if raw else torch.empty(0, dtype=storage_type.dtype)
            self._storages[key] = flat
        return self._storages[key]


def _archive_root(archive: zipfile.ZipFile) -> str:
    pkl = [n for n in archive.namelist() if n.endswith("/data.pkl")]
    if len(pkl) != 1:
        raise ValueError("not a zip-format torch.save archive (no single <root>/data.pkl)")
    return pkl[0][: -len("/data.pkl")]


def is_module_pickle(path: str | Path) -> bool:
    """True if ``path`` is a zip-format ``torch.save`` whose top object is a pickled class
    instance from outside torch (e.g. the authors' ``Network``), not a dict of tensors."""
    path = Path(path)
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        try:
            root = _archive_root(archive)
        except ValueError:
            return False
        head = archive.read(f"{root}/data.pkl")[:512]
    # a protocol-2 pickle of an object starts with PROTO 2, GLOBAL 'module\nname\n'; a dict with '}'
    if head[:3] != b"\x80\x02c" or b"\n" not in head[3:]:
        return False
    module = head[3:].split(b"\n", 1)[0].decode("ascii", "replace")
    return not module.startswith(("collections", "torch._utils", "builtins", "__builtin__"))


def _byteorder(archive: zipfile.ZipFile, root: str) -> str:
    try:
        return archive.read(f"{root}/byteorder").decode().strip()
    except KeyError:
        return "little"


def _collect(module: Any, prefix: str, out: dict[str, torch.Tensor]) -> None:
    """The ``state_dict()`` of a stubbed module tree (non-persistent buffers left out, as torch does)."""
    state = getattr(module, "__dict__", {})
    skip = set(state.get("_non_persistent_buffers_set", ()) or ())
    for group in ("_parameters", "_buffers"):
        for name, value in (state.get(group) or {}).items():
            if isinstance(value, torch.Tensor) and not (group == "_buffers" and name in skip):
                out[prefix + name] = value
    for name, child in (state.get("_modules") or {}).items():
        if child is not None:
            _collect(child, f"{prefix}{name}.", out)


def read_module_state_dict(path: str | Path) -> dict[str, torch.Tensor]:
    """State dict ``{key: tensor}`` of a pickled ``nn.Module`` file, read without executing it.

    Raises
    ------
    ValueError : not a zip-format module pickle, or no module tree inside.
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            root = _archive_root(archive)
            if _byteorder(archive, root) != "little" or np.little_endian is False:
                raise ValueError(f"{path}: only little-endian archives on little-endian hosts are supported")
            obj = _RestrictedUnpickler(archive.read(f"{root}/data.pkl"), archive, root).load()
    except (zipfile.BadZipFile, pickle.UnpicklingError, EOFError, KeyError, RuntimeError, TypeError, AttributeError, IndexError) as exc:
        # a damaged or hostile file ends here: nothing it names was imported or run
        raise ValueError(f"{path}: cannot read the module pickle ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(obj, Stub) or "_modules" not in obj.__dict__:
        raise ValueError(f"{path}: the pickle holds no nn.Module tree")
    out: dict[str, torch.Tensor] = {}
    _collect(obj, "", out)
    return out
