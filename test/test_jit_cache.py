"""The kernel cache is dropped when any physics source changes (numba checks only a kernel's
own file), and kept while none does."""
from tethernet_ros.physics.jit_cache import STAMP, drop_stale, sources_digest


def _cache(folder, names):
    folder.mkdir(exist_ok=True)
    for name in names:
        (folder / name).write_bytes(b'compiled')


def test_a_changed_source_drops_the_package_kernels_only(tmp_path):
    src = tmp_path / 'src'
    src.mkdir()
    (src / 'kernels.py').write_text('a = 1\n')
    (src / 'target.py').write_text('b = 1\n')
    sources = sorted(src.glob('*.py'))
    cache = tmp_path / 'cache'
    ours = ['kernels.advance-171.py311.nbi', 'kernels.advance-171.py311.1.nbc',
            'target.target_contact-10.py311.nbi']
    _cache(cache, ours + ['other.f-1.py311.nbi'])
    assert len(drop_stale(sources, [cache])) == 3           # no stamp yet: dropped
    assert sorted(p.name for p in cache.iterdir()) == ['other.f-1.py311.nbi', STAMP]
    assert (cache / STAMP).read_text() == sources_digest(sources)
    _cache(cache, ours)
    assert drop_stale(sources, [cache]) == []               # nothing changed: kept
    (src / 'target.py').write_text('b = 2\n')               # a callee changes
    assert len(drop_stale(sources, [cache])) == 3
    assert drop_stale(sources, [tmp_path / 'absent']) == []
