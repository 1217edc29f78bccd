"""numba's on-disk kernel cache, kept consistent with the sources it was compiled from.

numba re-checks a cached kernel against the modification time of its own source file only,
yet compiles every kernel it calls into its own cache entry: after an update that changes
target.py but not kernels.py, `advance_contact` would load the old target contact from the
cache and run it. So on import the physics package compares a digest of its kernel sources
(its modules that compile with numba) with the one stamped in each of its cache folders, and where
they differ drops the folder's cached kernels of this package (numba then compiles them
anew, once).
"""
from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

from numba.core import caching

STAMP = 'tethernet_ros_physics.sha256'
CACHE_SUFFIXES = ('.nbi', '.nbc')
KERNEL_MARKS = ('@njit', 'structref')  # a module with either compiles with numba


def sources_digest(sources: Iterable[Path]) -> str:
    """SHA-256 over the names and bytes of `sources` (in name order)."""
    digest = hashlib.sha256()
    for path in sorted(sources, key=lambda p: p.name):
        digest.update(path.name.encode() + b'\0' + path.read_bytes() + b'\0')
    return digest.hexdigest()


def drop_stale(sources: list[Path], cache_dirs: Iterable[Path]) -> list[Path]:
    """In each cache folder whose stamp is not the digest of `sources`: delete the cached
    kernels of those modules, then stamp it. Returns the files deleted."""
    digest, modules = sources_digest(sources), {p.stem for p in sources}
    dropped = []
    for folder in cache_dirs:
        stamp = folder / STAMP
        if not folder.is_dir() or (stamp.exists() and stamp.read_text() == digest):
            continue
        for path in folder.iterdir():
            if path.suffix in CACHE_SUFFIXES and path.name.split('.', 1)[0] in modules:
                path.unlink(missing_ok=True)
                dropped.append(path)
        try:
            stamp.write_text(digest)
        except OSError:
            pass  # a read-only cache: numba will not write there either
    return dropped


def cache_dirs(source: Path) -> set[Path]:
    """The folders numba may keep the cache of kernels defined in `source` in."""
    def probe():
        pass
    found = set()
    for locator in (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                    caching.UserWideCacheLocator):
        try:
            loc = locator.from_function(probe, str(source))
        except OSError:
            continue
        if loc is not None:
            found.add(Path(loc.get_cache_path()))
    return found


def drop_stale_kernels() -> list[Path]:
    """`drop_stale` for this package's kernel sources (its modules that compile with numba:
    jitted functions or structrefs) and their cache folders."""
    here = Path(__file__)
    sources = [p for p in sorted(here.parent.glob('*.py'))
               if p != here and any(mark in p.read_text() for mark in KERNEL_MARKS)]
    return drop_stale(sources, cache_dirs(sources[0]))
