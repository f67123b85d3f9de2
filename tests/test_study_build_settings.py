"""``[build]`` (issue 38): the scheduler and shared-cache settings, their precedence (command line,
then the environment, then the study file), and the shared video cache on a local fsspec store
(records name whole blobs; a damaged blob is missing; two writers of one key leave one good copy)."""

from __future__ import annotations

import hashlib
import threading
from pathlib import Path

import pytest

from study.manifest.fields import Table
from study.stimuli.parse_build import (
    CACHE_ENV,
    SCHEDULER_ENV,
    BuildSettings,
    parse_build,
    resolve_build,
)
from study.stimuli.render_plan import Product
from study.stimuli.shared_cache import SharedCache


def _table(values: dict) -> Table:
    return Table(values, "build", "study.toml")


def test_build_table_and_precedence(tmp_path):
    s = parse_build(_table({"scheduler": "tcp://head:8786", "cache": "cache"}), tmp_path)
    assert s == BuildSettings("tcp://head:8786", str((tmp_path / "cache").resolve()))
    assert parse_build(None, tmp_path) == BuildSettings()
    env = {SCHEDULER_ENV: "tcp://env:8786", CACHE_ENV: "s3://bucket/b2f"}
    assert resolve_build(s, environ=env) == BuildSettings("tcp://env:8786", "s3://bucket/b2f")
    assert resolve_build(s, "tcp://cli:8786", "file:///srv/c", environ=env) == BuildSettings("tcp://cli:8786", "file:///srv/c")
    assert resolve_build(s, environ={}) == s


@pytest.mark.parametrize(("values", "message"), [
    ({"scheduler": "head:8786"}, r"study\.toml.*scheduler.*tcp://HOST:8786"),
    ({"cache": " "}, r"study\.toml.*cache.*must not be empty"),
    ({"workers": 4}, r"study\.toml.*workers"),
])
def test_bad_build_table_is_one_error_naming_the_key(tmp_path, values, message):
    with pytest.raises(ValueError, match=message):
        parse_build(_table(values), tmp_path)


def _product(data: bytes, key: str = "k1") -> Product:
    return Product(key=key, sha256=hashlib.sha256(data).hexdigest(), bytes=len(data), frames=30, width=128,
                   height=64, fps=30, duration_s=1.0)


def test_shared_cache_round_trip_and_damage(tmp_path):
    cache = SharedCache((tmp_path / "store").as_uri())
    video, poster = b"\x00video" * 1000, b"\x89PNG poster"
    product = _product(video)
    assert cache.fetch(product.key, tmp_path / "v.mp4", tmp_path / "p.png") is None
    cache.put(product, video, poster)
    assert cache.fetch(product.key, tmp_path / "v.mp4", tmp_path / "p.png")["sha256"] == product.sha256
    assert (tmp_path / "v.mp4").read_bytes() == video and (tmp_path / "p.png").read_bytes() == poster
    blob = tmp_path / "store" / "blobs" / f"{product.sha256}.mp4"
    blob.write_bytes(b"\x01" + video[1:])  # damaged in place, same size
    assert cache.fetch(product.key, tmp_path / "w.mp4", tmp_path / "q.png") is None
    assert not (tmp_path / "w.mp4").exists()


def test_two_writers_of_one_key_leave_one_whole_copy(tmp_path):
    url = (tmp_path / "store").as_uri()
    video, poster = bytes(range(256)) * 4000, b"poster"
    product = _product(video)
    errors: list[BaseException] = []

    def write() -> None:
        try:
            for _ in range(20):
                SharedCache(url).put(product, video, poster)
        except BaseException as exc:  # noqa: BLE001 - reported by the assertion below
            errors.append(exc)

    threads = [threading.Thread(target=write) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    store = Path(tmp_path / "store")
    assert sorted(p.name for p in store.rglob("*") if p.is_file()) == sorted(
        [f"{product.sha256}.mp4", f"{product.sha256}.png", f"{product.key}.json"])
    assert SharedCache(url).fetch(product.key, tmp_path / "v.mp4", tmp_path / "p.png") is not None


def test_asset_bundle_carries_a_gltf_with_its_files(tmp_path):
    """A worker without the client's filesystem gets the character, its buffers and textures and
    its default mapping, written once under the bundle's hash."""
    import json as _json

    from study.stimuli.render_assets import collect_assets, materialise

    src = tmp_path / "client" / "avatar"
    (src / "tex").mkdir(parents=True)
    (src / "avatar.bin").write_bytes(b"\x00\x01" * 50)
    (src / "tex" / "skin.png").write_bytes(b"\x89PNG skin")
    (src / "avatar.gltf").write_text(_json.dumps({"buffers": [{"uri": "avatar.bin"}], "images": [
        {"uri": "tex/skin.png"}, {"uri": "data:image/png;base64,AAAA"}]}))
    (src / "avatar.mapping.toml").write_text("[joints]\n")
    bundle = collect_assets({"character": src / "avatar.gltf", "width": 64})
    assert bundle is not None and bundle.sha256 == bundle.digest()
    assert sorted(bundle.files) == ["character/avatar.bin", "character/avatar.gltf",
                                    "character/avatar.mapping.toml", "character/tex/skin.png"]
    paths = materialise(bundle, tmp_path / "worker")
    assert paths == {"character": tmp_path / "worker" / bundle.sha256 / "character" / "avatar.gltf"}
    for name, data in bundle.files.items():
        assert (tmp_path / "worker" / bundle.sha256 / name).read_bytes() == data
    assert collect_assets({"width": 64}) is None

    (src / "avatar.gltf").write_text(_json.dumps({"buffers": [{"uri": "../outside.bin"}]}))
    with pytest.raises(ValueError, match=r"outside\.bin.*outside the character's folder"):
        collect_assets({"character": src / "avatar.gltf"})
