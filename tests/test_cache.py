"""models.cache: atomic, checksummed entries; corrupt or partial entries are recomputed."""
import multiprocessing as mp

import numpy as np
import pytest

from vlrc_eval.models.cache import OutputCache, cache_key, image_digest


def test_roundtrip_and_key(tmp_path):
    cache = OutputCache(tmp_path)
    key = cache_key({"model_sha256": "ab", "preprocessing": {"mean": [0, 0, 0]}}, "img")
    assert key != cache_key({"model_sha256": "ab", "preprocessing": {"mean": [0, 0, 1]}}, "img")
    assert key != cache_key({"model_sha256": "ab", "preprocessing": {"mean": [0, 0, 0]}}, "im2")
    assert cache.get(key) is None and cache.misses == 1
    value = np.random.default_rng(0).standard_normal((3, 4, 5))
    out, computed = cache.get_or_compute(key, lambda: value)
    assert computed and out.dtype == np.float16
    again, computed = cache.get_or_compute(key, lambda: pytest.fail("recomputed"))
    assert not computed and cache.hits == 1
    np.testing.assert_array_equal(again, value.astype(np.float16))
    assert not list(tmp_path.rglob("*.tmp"))


def test_float16_overflow_kept_as_float32(tmp_path):
    cache = OutputCache(tmp_path)
    out, _ = cache.get_or_compute("k" * 64, lambda: np.array([1e6, -2.0]))
    assert out.dtype == np.float32 and out[0] == 1e6


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_corrupt_entries_are_recomputed(tmp_path, damage):
    cache = OutputCache(tmp_path)
    key = "c" * 64
    value = np.arange(100, dtype=np.float32).reshape(10, 10)
    cache.put(key, value.astype(np.float16))
    path = cache.path(key)
    data = bytearray(path.read_bytes())
    if damage == "truncate":
        data = data[:-7]
    elif damage == "flip":
        data[-3] ^= 0x10
    elif damage == "garbage":
        data = bytearray(b"not a cache entry")
    else:
        data = bytearray()
    path.write_bytes(bytes(data))
    assert cache.get(key) is None and cache.corrupt == 1
    out, computed = cache.get_or_compute(key, lambda: value)
    assert computed
    np.testing.assert_array_equal(OutputCache(tmp_path).get(key), value.astype(np.float16))


def _writer(root, seed, n):
    cache = OutputCache(root)
    rng = np.random.default_rng(seed)
    for i in range(n):
        key = f"{i % 5:064d}"
        cache.get_or_compute(key, lambda: np.full((64, 64), i % 5, np.float32)
                             + 0 * rng.random())


def test_two_processes_sharing_a_cache(tmp_path):
    ctx = mp.get_context("fork")
    procs = [ctx.Process(target=_writer, args=(tmp_path, s, 40)) for s in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    cache = OutputCache(tmp_path)
    for i in range(5):
        np.testing.assert_array_equal(cache.get(f"{i:064d}"), np.full((64, 64), i, np.float16))
    assert cache.corrupt == 0 and not list(tmp_path.rglob("*.tmp"))


def test_image_digest_is_content(tmp_path):
    (tmp_path / "a.png").write_bytes(b"\x89PNG same")
    (tmp_path / "b.png").write_bytes(b"\x89PNG same")
    assert image_digest(tmp_path / "a.png") == image_digest(tmp_path / "b.png")


def test_float32_entries_have_their_own_key(tmp_path):
    """--cache-dtype float32 never reads a float16 entry of the same key (or the reverse)."""
    from vlrc_eval.errors import ConfigError

    value = (np.arange(12, dtype=np.float32) / 3.0).reshape(3, 4)
    half, computed = OutputCache(tmp_path).get_or_compute("d" * 64, lambda: value)
    assert computed and half.dtype == np.float16
    full, computed = OutputCache(tmp_path, "float32").get_or_compute("d" * 64, lambda: value)
    assert computed and full.dtype == np.float32
    np.testing.assert_array_equal(full, value)
    again, computed = OutputCache(tmp_path).get_or_compute("d" * 64, lambda: value * 0)
    assert not computed and again.dtype == np.float16
    labels, _ = OutputCache(tmp_path, "float32").get_or_compute(
        "e" * 64, lambda: np.ones((2, 2), np.uint8), dtype=np.uint8)
    assert labels.dtype == np.uint8  # integer products are stored as they are
    with pytest.raises(ConfigError, match="--cache-dtype: expected one of float16, float32"):
        OutputCache(tmp_path, "bfloat16")
