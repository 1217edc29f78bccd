"""The documentation: the README's length, every link in README.md and docs/ resolving, the
version the package carries, and the API reference built by rosdoc2 without a warning."""
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import tethernet_ros

from conftest import CONFIG_DIR

ROOT = CONFIG_DIR.parent
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'docs').glob('*.md'))]
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')
FENCE = re.compile(r'^```.*?^```', re.S | re.M)


def _anchors(page: Path) -> set[str]:
    """GitHub's heading anchors of a Markdown page."""
    text = FENCE.sub('', page.read_text())
    return {re.sub(r'[^\w\- ]', '', h.strip().lower()).replace(' ', '-')
            for h in re.findall(r'^#+ (.*)$', text, re.M)}


def _links():
    for page in PAGES:
        for target in LINK.findall(FENCE.sub('', page.read_text())):
            yield page, target


def _link_openings(page: Path) -> int:
    """How many `](` (the opening of a link's target) a page has outside its code fences,
    counted line by line: not by LINK and FENCE, which it checks."""
    count, fenced = 0, False
    for line in page.read_text().splitlines():
        if line.startswith('```'):
            fenced = not fenced
        elif not fenced:
            count += line.count('](')
    return count


def test_the_readme_is_short():
    assert len((ROOT / 'README.md').read_text().splitlines()) <= 250


def test_every_link_in_the_readme_and_docs_resolves():
    # the pages read: the README and every Markdown page in docs/ (listed apart from PAGES)
    assert PAGES[0] == ROOT / 'README.md' and [p.name for p in PAGES[1:]] == sorted(
        f for f in os.listdir(ROOT / 'docs') if f.endswith('.md'))
    checked = external = 0
    for page, target in _links():
        if re.match(r'[a-z]+://|mailto:', target):
            external += 1
            continue  # no network here: external links are not followed
        path, _, anchor = target.partition('#')
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f'{page.name}: {target} does not exist'
        if anchor:
            assert anchor in _anchors(resolved), f'{page.name}: {target}: no such heading'
        checked += 1
    # every link the pages have was checked or is external: as many as their `](` (a link
    # LINK does not parse, e.g. one with a title, would go unchecked), and there are some
    openings = sum(_link_openings(page) for page in PAGES)
    assert checked and checked + external == openings, (checked, external, openings)


def test_every_docs_page_is_linked_from_the_readme_and_the_docs_index():
    for index in (ROOT / 'README.md', ROOT / 'docs' / 'README.md'):
        linked = {(index.parent / t.partition('#')[0]).resolve() for p, t in _links()
                  if p == index}
        for page in PAGES[1:]:
            if page.name != 'README.md':
                assert page.resolve() in linked, f'{index}: no link to {page.name}'


def test_package_xml_setup_py_and_the_changelog_carry_one_version():
    version = ET.parse(ROOT / 'package.xml').getroot().findtext('version')
    setup_py = re.search(r"version='([^']+)'", (ROOT / 'setup.py').read_text()).group(1)
    changelog = (ROOT / 'CHANGELOG.rst').read_text()
    released = re.findall(r'^(\d+\.\d+\.\d+) \(\d{4}-\d\d-\d\d\)\n-+$', changelog, re.M)
    assert version == setup_py == tethernet_ros.__version__ == released[0]


def test_the_api_reference_builds_without_warnings(tmp_path):
    bin_dir = str(Path(sys.executable).parent)  # rosdoc2 calls sphinx-apidoc from PATH
    env = {**os.environ, 'PATH': bin_dir + os.pathsep + os.environ.get('PATH', '')}
    proc = subprocess.run([str(Path(bin_dir) / 'rosdoc2'), 'build', '--package-path',
                           str(ROOT), '--output-directory', str(tmp_path / 'out')],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-3000:]
    problems = [line for line in log.splitlines() if re.search(r'WARNING|ERROR|CRITICAL', line)
                and not line.startswith('[rosdoc2] [INFO]')]
    assert not problems, '\n'.join(problems)
    html = tmp_path / 'out' / 'tethernet_ros'
    for page in ('index.html', 'modules.html', 'interface.html', 'validation.html',
                 'tethernet_ros.capture.run.html'):
        assert (html / page).is_file(), page
    assert 'CaptureRun' in (html / 'tethernet_ros.capture.run.html').read_text()
