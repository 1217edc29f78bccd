"""Checks of the command line's paths and numbers, made before anything runs or is written."""
from __future__ import annotations

import argparse
import contextlib
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

from tethernet_ros.errors import ConfigWarning, InputError

MCAP_MAGIC = b'\x89MCAP0\r\n'


def input_file(path: Path, what: str) -> Path:
    """`path` if it is an existing file, else an InputError naming `what` and the path."""
    if not path.exists():
        raise InputError(f'{what} {path}: no such file')
    if path.is_dir():
        raise InputError(f'{what} {path}: is a directory, expected a file')
    return path


def log_file(path: Path, what: str = 'log') -> Path:
    """The run log as its readers take it, once every file of it starts like an MCAP file
    (its magic bytes): the MCAP file of a one-file bag (given as its bag directory or as the
    file itself), the directory of a split bag."""
    from tethernet_ros.logs.bag import LogError, bag_files
    try:
        files = bag_files(path)
    except LogError as exc:
        raise InputError(f'{what} {exc}') from None
    for file in files:
        input_file(file, what)
        with open(file, 'rb') as fh:
            head = fh.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            kind = 'an empty file' if not head else 'it does not start with the MCAP magic bytes'
            raise InputError(f'{what} {file}: not an MCAP log ({kind})')
    return files[0] if len(files) == 1 else Path(path)


def output_dir(path: Path, option: str) -> Path:
    """`path` if it is a directory or can be made one (its nearest existing parent is one)."""
    if path.exists() and not path.is_dir():
        raise InputError(f'{option} {path}: exists and is not a directory')
    _creatable(path, path, option)
    return path


def output_file(path: Path, option: str, *, overwrite: bool = True) -> Path:
    """`path` if a file can be written there (not a directory; its parents can be made)."""
    if path.is_dir():
        raise InputError(f'{option} {path}: is a directory, expected a file name')
    if path.exists() and not overwrite:
        raise InputError(f'{option} {path}: exists; remove it or choose another name')
    _creatable(path.parent, path, option)
    return path


def _creatable(start: Path, path: Path, option: str) -> None:
    for parent in (start, *start.parents):
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f'{option} {path}: {parent} is not a directory')
            return


def int_in(lo: int, hi: int):
    """An argparse type: an integer in [lo, hi]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f'{text!r}: must be an integer in [{lo}, {hi}]')
        return value
    return parse


@contextlib.contextmanager
def config_warnings_as_lines(prog: str) -> Iterator[None]:
    """While active, a ConfigWarning prints as one line `prog: warning: ...` on stderr; other
    warnings show as usual."""
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ConfigWarning):
            print(f'{prog}: warning: {message}', file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = default

