"""Reading run logs back: info, the recorded configuration, recovery of truncated files.

Every function takes a bag directory (one file or split) or one .mcap file inside it
(logs/bag.py `bag_files`).
Reading needs no rclpy: mcap's readers and mcap-ros2-support's decoder.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from tethernet_ros.config import Config, load_config
from tethernet_ros.logs.bag import (
    LogError,
    bag_files,
    bag_metadata,
    bag_of,
    create_bag,
    mcap_files,
    mcap_path,
    summary_of,
    write_metadata,
)
from tethernet_ros.logs.writer import METADATA_RESULT, METADATA_RUN

MCAP_MAGIC = b'\x89MCAP0\r\n'


def _file_metadata(path: Path) -> dict[str, dict[str, str]]:
    """Metadata records by name of one complete or truncated file."""
    out = {}
    try:
        with open(path, 'rb') as fh:
            for record in make_reader(fh).iter_metadata():
                out[record.name] = dict(record.metadata)
        return out
    except (McapError, OSError, ValueError, EOFError):
        pass
    with open(path, 'rb') as fh:  # truncated (no footer): stream what is there
        try:
            for record in NonSeekingReader(fh).iter_metadata():
                out[record.name] = dict(record.metadata)
        except (McapError, ValueError, EOFError):
            pass
    return out


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """Metadata records by name, from complete or truncated files; of a split bag, the
    records of every file (the run's in each, the result in the last)."""
    out = {}
    for file in bag_files(path):
        out.update(_file_metadata(file))
    return out


def logged_config(path: Path, meta: dict | None = None) -> Config:
    """The configuration a log was recorded with (`meta`: its metadata, if already read)."""
    meta = read_metadata(path) if meta is None else meta
    if METADATA_RUN not in meta:
        raise LogError(f'{path}: no {METADATA_RUN!r} metadata; not a tethernet run log')
    return load_config(text=meta[METADATA_RUN]['config_yaml'])


def info(path: Path) -> dict:
    """Topics, counts, duration, configuration summary and result of a complete log (every
    file of a split bag)."""
    files = bag_files(path)
    bag_meta = bag_metadata(files)['rosbag2_bagfile_information']  # as metadata.yaml has it
    topics = {t['topic_metadata']['name']: {'type': t['topic_metadata']['type'],
                                            'messages': t['message_count']}
              for t in bag_meta['topics_with_message_count']}
    meta = read_metadata(path)
    cfg = logged_config(path, meta)
    result = json.loads(meta[METADATA_RESULT]['json']) if METADATA_RESULT in meta else None
    bag = bag_of(files[0])
    return {'path': str(files[0]), 'bag': str(bag) if bag else None,
            'files': [str(f) for f in files], 'messages': bag_meta['message_count'],
            'duration_s': bag_meta['duration']['nanoseconds'] / 1e9,
            'topics': topics, 'source': meta[METADATA_RUN].get('source'),
            'package_version': meta[METADATA_RUN].get('package_version'),
            'config': {'seed': cfg.run.seed, 'launch.block_mass_kg': cfg.launch.block_mass_kg,
                       'launch.speed_mps': cfg.launch.speed_mps,
                       'net.subdivisions': cfg.net.subdivisions,
                       'target.enabled': cfg.target.enabled,
                       'target.spin_rate_deg_s': cfg.target.spin_rate_deg_s,
                       'contact.self_enabled': cfg.contact.self_enabled},
            'result': result}


def _complete(path: Path) -> bool:
    try:
        summary_of(path)
    except LogError:
        return False
    return True


def recover(broken: Path, fixed: Path) -> str:
    """Rewrite a truncated log into the new bag directory `fixed`: every file that is
    complete copied, every other (a killed run's last) made a valid, indexed MCAP file
    (pymcap-cli's recover, keeping every finished chunk), renamed as rosbag2 names a bag's
    files, and the metadata.yaml of what it kept. The broken log is left as it is."""
    broken = Path(broken)
    sources = mcap_files(broken) if broken.is_dir() else bag_files(broken)
    if not sources:
        raise LogError(f'{broken}: no .mcap file to recover')
    exe = shutil.which('pymcap-cli', path=str(Path(sys.executable).parent)) or shutil.which(
        'pymcap-cli')
    fixed = Path(fixed)
    create_bag(fixed)
    outs, truncated = [], 0
    for src in sources:
        if src.stat().st_size <= len(MCAP_MAGIC):
            continue  # killed before its first write reached the disk: nothing to keep
        out = mcap_path(fixed, len(outs))
        if _complete(src):
            shutil.copyfile(src, out)
        elif exe is None:
            shutil.rmtree(fixed)
            raise LogError('pymcap-cli is not installed (pip install pymcap-cli)')
        else:
            proc = subprocess.run([exe, 'recover', str(src), '-o', str(out)],
                                  capture_output=True, text=True)
            if proc.returncode not in (0, 3):
                shutil.rmtree(fixed)
                raise LogError(f'recover failed: {proc.stderr.strip() or proc.stdout.strip()}')
            truncated += 1
        outs.append(out)
    if not outs:
        shutil.rmtree(fixed)
        raise LogError(f'{broken}: every .mcap file is empty; nothing to recover')
    write_metadata(outs)
    files = f' ({len(outs)} files)' if len(outs) > 1 else ''
    return (f'the input was complete{files}' if not truncated
            else f'the input was truncated: everything before the break was kept{files}')
