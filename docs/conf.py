"""Sphinx configuration of the tethernet_ros documentation, as rosdoc2 builds it.

rosdoc2 copies this directory into its own Sphinx project, runs sphinx-apidoc over the
package (the `modules` page) and adds the package's README, CHANGELOG.rst and package.xml
under `standard_docs/`. This file only adds what that project lacks: Markdown pages (MyST),
the figures of `bench/results/` the pages show, and plain-text lists in docstrings.
"""
import re
import shutil
from pathlib import Path

import tethernet_ros

project = 'tethernet_ros'
extensions = ['myst_parser']
source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
myst_heading_anchors = 3
# README.md here is the GitHub index of docs/ (included by index.rst, not a page of its
# own); rosdoc2's copy of the root README links docs/*.md as GitHub sees them, so it is not
# built either: the same text is this tree's pages.
exclude_patterns = ['README.md', '__readme_include.rst', 'standards.rst',
                    'standard_docs/README.rst', 'standard_docs/original/**']
rosdoc2_settings = {'enable_breathe': False, 'enable_exhale': False}
autodoc_default_options = {'members': True, 'undoc-members': False}

# The pages show figures from ../bench/results (where their commands write them); in
# rosdoc2's copy of this directory that path is outside the tree, so copy them beside it.
_SOURCE = Path(tethernet_ros.__file__).resolve().parents[1] / 'bench' / 'results'
_HERE = Path.cwd()  # Sphinx runs this file from the project directory
if _SOURCE.is_dir() and _SOURCE != (_HERE.parent / 'bench' / 'results').resolve():
    shutil.copytree(_SOURCE, _HERE.parent / 'bench' / 'results', dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns('*.json', '*.jsonl', '*.csv'))

_LIST_ITEM = re.compile(r'^\s*- ')
_MARKUP = re.compile(r'([|*])|(?<=\w)(_)(?=\W|$)')


def _plain_text_docstrings(app, what, name, obj, options, lines):
    """The docstrings are plain text: `|x|` is an absolute value, `a * b` a product, `name_`
    a name, and lists are "...:" then "- item" lines (continuations indented). Escape what is
    markup in reStructuredText, and give lists the blank lines it needs around them."""
    out, in_list = [], False
    for line in (_MARKUP.sub(lambda m: '\\' + m.group(0), line) for line in lines):
        item = bool(_LIST_ITEM.match(line))
        if item and not in_list and out and out[-1].strip():
            out.append('')
        elif in_list and not item and line.strip() and not line.startswith(' '):
            out.append('')
        if item:
            in_list = True
        elif not line.strip() or not line.startswith(' '):
            in_list = False
        out.append(line)
    lines[:] = out


def setup(app):
    """Read the docstrings as plain text."""
    app.connect('autodoc-process-docstring', _plain_text_docstrings)
