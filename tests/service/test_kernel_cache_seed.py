"""HNS_NUMBA_CACHE_SEED: python -m service copies a prebuilt kernel cache into NUMBA_CACHE_DIR before its
workers start (the image's, built once by the Dockerfile; tests/deploy/test_image.py checks that a
container then compiles nothing). Here the copy itself: what is copied, what is kept, what is refused."""

from __future__ import annotations

import json
import os

from service.__main__ import _seed_kernel_cache
from service.settings import Settings


def _tree(root) -> dict[str, tuple[bytes, int]]:
    out = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            p = os.path.join(dirpath, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = (fh.read(), os.stat(p).st_mtime_ns)
    return out


def test_the_seed_is_copied_with_its_times_and_a_present_file_is_kept(tmp_path, monkeypatch) -> None:
    seed, cache = tmp_path / "seed", tmp_path / "cache"
    (seed / "opt" / "venv" / "hns_core").mkdir(parents=True)
    (seed / "opt" / "venv" / "hns_core" / "frames._chunk_loops-42.py311.nbi").write_bytes(b"index")
    (seed / "opt" / "venv" / "hns_core" / "frames._chunk_loops-42.py311.1.nbc").write_bytes(b"code")
    os.utime(seed / "opt" / "venv" / "hns_core" / "frames._chunk_loops-42.py311.nbi", ns=(10**18, 10**18))
    (cache / "opt" / "venv" / "hns_core").mkdir(parents=True)
    (cache / "opt" / "venv" / "hns_core" / "frames._chunk_loops-42.py311.1.nbc").write_bytes(b"newer")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    _seed_kernel_cache(Settings(numba_cache_seed=str(seed)), "info")
    got = _tree(cache)
    index = os.path.join("opt", "venv", "hns_core", "frames._chunk_loops-42.py311.nbi")
    code = os.path.join("opt", "venv", "hns_core", "frames._chunk_loops-42.py311.1.nbc")
    assert got[index] == (b"index", 10**18)  # copied, its time kept
    assert got[code][0] == b"newer"  # what the cache held already stays
    assert _tree(seed)[code][0] == b"code"  # the seed is only read


def test_an_empty_cache_directory_is_made(tmp_path, monkeypatch) -> None:
    seed, cache = tmp_path / "seed", tmp_path / "not" / "yet"
    seed.mkdir()
    (seed / "a.nbi").write_bytes(b"x")
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    _seed_kernel_cache(Settings(numba_cache_seed=str(seed)), "info")
    assert (cache / "a.nbi").read_bytes() == b"x"


def test_without_a_seed_nothing_happens_and_a_bad_one_is_a_json_warning(tmp_path, monkeypatch, capfd) -> None:
    import logging

    cache = tmp_path / "cache"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    _seed_kernel_cache(Settings(), "info")
    assert not cache.exists()
    logger = logging.getLogger("hns")
    monkeypatch.setattr(logger, "handlers", [])  # configure_logging adds its JSON handler afresh
    _seed_kernel_cache(Settings(numba_cache_seed=str(tmp_path / "missing")), "info")
    assert not cache.exists()
    lines = [json.loads(line) for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert any(r["level"] == "WARNING" and "is not a directory" in r["message"] for r in lines), lines
    monkeypatch.delenv("NUMBA_CACHE_DIR")
    _seed_kernel_cache(Settings(numba_cache_seed=str(tmp_path)), "info")
    lines = [json.loads(line) for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert any("NUMBA_CACHE_DIR is not set" in r["message"] for r in lines), lines
