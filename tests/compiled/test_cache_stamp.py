"""numba's cache is cleared when any module of the compiled package changes (numba itself
misses a change in a module whose functions another module's kernel inlines)."""

from __future__ import annotations

import shutil
from pathlib import Path

from wmm_gym.compiled import cache_stamp


def _package(tmp_path: Path) -> Path:
    folder = tmp_path / "compiled"
    (folder / "__pycache__").mkdir(parents=True)
    (folder / "a.py").write_text("X = 1\n")
    (folder / "b.py").write_text("Y = 2\n")
    return folder


def _kernels(folder: Path) -> list[str]:
    cache = folder / "__pycache__"
    for name in ("a.run-1.py311.nbi", "a.run-1.py311.1.nbc"):
        (cache / name).write_bytes(b"compiled")
    return sorted(p.name for p in cache.iterdir() if p.suffix in (".nbi", ".nbc"))


def test_a_change_in_any_module_clears_the_cached_kernels_once(tmp_path):
    folder = _package(tmp_path)
    _kernels(folder)
    assert cache_stamp.ensure_fresh(folder)  # no stamp yet: compiled from unknown sources
    assert _kernels(folder) and not cache_stamp.ensure_fresh(folder)  # stamped: kept
    assert len(list((folder / "__pycache__").glob("*.nb?"))) == 2
    (folder / "b.py").write_text("Y = 3\n")  # another module than the kernel's own
    assert cache_stamp.ensure_fresh(folder)
    assert list((folder / "__pycache__").glob("*.nb?")) == []
    assert not cache_stamp.ensure_fresh(folder)


def test_the_digest_covers_every_module_and_its_name(tmp_path):
    folder = _package(tmp_path)
    d0 = cache_stamp.sources_digest(folder)
    (folder / "c.py").write_text("")
    d1 = cache_stamp.sources_digest(folder)
    shutil.move(folder / "c.py", folder / "d.py")
    assert len({d0, d1, cache_stamp.sources_digest(folder)}) == 3


def test_a_folder_that_cannot_be_written_is_left_alone(tmp_path, monkeypatch):
    folder = _package(tmp_path)
    _kernels(folder)

    def refuse(*args, **kwargs):
        raise PermissionError("read-only")

    monkeypatch.setattr(cache_stamp, "atomic_write", refuse)
    monkeypatch.setattr(Path, "unlink", refuse)
    assert cache_stamp.ensure_fresh(folder) is False
    assert len(list((folder / "__pycache__").glob("*.nb?"))) == 2


def test_the_package_s_own_cache_is_stamped_with_its_sources():
    stamp = Path(cache_stamp.__file__).parent / "__pycache__" / "kernel-sources.sha256"
    assert stamp.read_text().strip() == cache_stamp.sources_digest()
