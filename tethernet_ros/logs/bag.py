"""Run logs as rosbag2 bag directories: `<name>/<name>_0.mcap` (and, split, `<name>_1.mcap`,
...) and `<name>/metadata.yaml`.

metadata.yaml follows what Jazzy's rosbag2 writes (version 9: offered QoS profiles as a
list with named policies, type description hashes, ros_distro; every file in
`relative_file_paths` and one `files` entry each). It is built from the MCAP files' own
summaries and channel metadata, so it always agrees with the files (readers such as
`rosbags` match the two), and written atomically (a temporary file renamed over it). Every
reader takes a bag directory or one .mcap file through `bag_files`.
"""
from __future__ import annotations

import os
from pathlib import Path, PurePath

import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader

from tethernet_ros.errors import TethernetError

METADATA_FILE = 'metadata.yaml'
BAG_VERSION = 9
ROS_DISTRO = 'jazzy'


class _Dumper(yaml.SafeDumper):
    """Block YAML as yaml-cpp writes it: no anchors, sequences indented under their key."""

    def ignore_aliases(self, data) -> bool:
        return True

    def increase_indent(self, flow: bool = False, indentless: bool = False):
        return super().increase_indent(flow, False)


_INFINITE = {'sec': 9223372036, 'nsec': 854775807}  # RMW_DURATION_INFINITE
# what rosbag2 records for our publishers (reliable, volatile; history is not discovered)
OFFERED_QOS = [{'history': 'unknown', 'depth': 0, 'reliability': 'reliable',
                'durability': 'volatile', 'deadline': _INFINITE, 'lifespan': _INFINITE,
                'liveliness': 'automatic', 'liveliness_lease_duration': _INFINITE,
                'avoid_ros_namespace_conventions': False}]
# the same as the YAML text of an MCAP channel's `offered_qos_profiles`
OFFERED_QOS_YAML = yaml.dump(OFFERED_QOS, Dumper=_Dumper, sort_keys=False)


class LogError(TethernetError):
    """A run log cannot be read or written as asked."""


def mcap_path(bag: Path, index: int = 0) -> Path:
    """The MCAP file number `index` of a bag directory, named as rosbag2 names it."""
    return bag / f'{bag.name}_{index}.mcap'


def _file_index(path: Path) -> tuple[int, str]:
    """Sort key of a bag's files: the number after the last `_` (rosbag2's split index)."""
    number = path.stem.rpartition('_')[2]
    return (int(number) if number.isdigit() else -1, path.name)


def mcap_files(bag: Path) -> list[Path]:
    """Every .mcap file in a bag directory, listed or not, in split order (recovery)."""
    return sorted(Path(bag).glob('*.mcap'), key=_file_index)


def _exists(bag: Path) -> str:
    return (f'{bag}: already exists; a run log is written as a new rosbag2 bag directory: '
            'give a path that does not exist yet')


def refuse_existing(bag: Path) -> None:
    """Raise LogError if `bag` exists (a check before work that would end in create_bag)."""
    if bag.exists():
        raise LogError(_exists(bag))


def create_bag(bag: Path) -> Path:
    """Create the empty bag directory `bag` (never an existing one); return its MCAP path."""
    bag.parent.mkdir(parents=True, exist_ok=True)
    try:
        bag.mkdir()
    except FileExistsError:
        raise LogError(_exists(bag)) from None
    return mcap_path(bag)


def _qos(text: str) -> list:
    """A channel's offered QoS profiles (YAML text) as metadata.yaml lists them."""
    try:
        profiles = yaml.safe_load(text)
    except yaml.YAMLError:
        return []
    return profiles if isinstance(profiles, list) else []


def summary_of(mcap: Path):
    """The summary of a complete (indexed) MCAP file; LogError if it has none."""
    try:
        with open(mcap, 'rb') as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, OSError, ValueError, EOFError) as exc:
        raise LogError(f'{mcap}: not a complete MCAP file ({exc}); try '
                       '`tethernet log recover`') from None
    if summary is None or summary.statistics is None:
        raise LogError(f'{mcap}: no summary (the writer did not finish); try '
                       '`tethernet log recover`')
    return summary


def _span(stats) -> tuple[int, int]:
    """(start, end) of a file's messages in ns; (0, 0) without messages."""
    if not stats.message_count:
        return 0, 0
    return stats.message_start_time, stats.message_end_time


def file_metadata(mcap: Path) -> dict:
    """What metadata.yaml takes from one complete (indexed) MCAP file: its entry in `files`
    and its topics (type, serialisation, QoS, type hash, message count), in channel order.
    The file's summary is read once here; a split bag's writer keeps these, not summaries."""
    summary = summary_of(mcap)
    stats = summary.statistics
    topics: dict[str, dict] = {}
    for cid, ch in sorted(summary.channels.items()):
        entry = topics.setdefault(ch.topic, {'topic_metadata': {
            'name': ch.topic, 'type': summary.schemas[ch.schema_id].name,
            'serialization_format': ch.message_encoding,
            'offered_qos_profiles': _qos(ch.metadata.get('offered_qos_profiles', '')),
            'type_description_hash': ch.metadata.get('topic_type_hash', '')},
            'message_count': 0})
        entry['message_count'] += stats.channel_message_counts.get(cid, 0)
    start, end = _span(stats)
    return {'file': {'path': mcap.name, 'starting_time': {'nanoseconds_since_epoch': start},
                     'duration': {'nanoseconds': end - start},
                     'message_count': stats.message_count},
            'topics': topics}


def bag_metadata(files: list[Path], per_file: list[dict] | None = None) -> dict:
    """rosbag2's metadata.yaml content for a bag of complete (indexed) MCAP files, in order
    (`per_file`: their file_metadata, if already read)."""
    per_file = [file_metadata(f) for f in files] if per_file is None else per_file
    topics: dict[str, dict] = {}
    spans, total = [], 0
    for meta in per_file:
        for name, t in meta['topics'].items():
            entry = topics.setdefault(name, {'topic_metadata': t['topic_metadata'],
                                             'message_count': 0})
            entry['message_count'] += t['message_count']
        f = meta['file']
        if f['message_count']:
            start = f['starting_time']['nanoseconds_since_epoch']
            spans.append((start, start + f['duration']['nanoseconds']))
        total += f['message_count']
    start = min(s for s, _ in spans) if spans else 0
    end = max(e for _, e in spans) if spans else 0
    return {'rosbag2_bagfile_information': {
        'version': BAG_VERSION, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': end - start},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': total, 'topics_with_message_count': list(topics.values()),
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [Path(f).name for f in files],
        'files': [meta['file'] for meta in per_file],
        'custom_data': None, 'ros_distro': ROS_DISTRO}}


def write_metadata(files: list[Path], per_file: list[dict] | None = None) -> Path:
    """Write (atomically) the metadata.yaml of the bag directory holding `files`
    (`per_file`: their file_metadata, if already read)."""
    files = [Path(f) for f in files]
    text = yaml.dump(bag_metadata(files, per_file), Dumper=_Dumper, sort_keys=False,
                     default_flow_style=False)
    target = files[0].parent / METADATA_FILE
    tmp = target.with_name(f'.{METADATA_FILE}.tmp')
    with open(tmp, 'w') as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, target)
    return target


def bag_of(mcap: Path) -> Path | None:
    """The bag directory an MCAP file belongs to (its folder, if that has a metadata.yaml)."""
    return mcap.parent if (mcap.parent / METADATA_FILE).is_file() else None


def bag_files(path: Path) -> list[Path]:
    """The MCAP files of a run log, in order: a .mcap file given itself; a bag directory's
    as its metadata.yaml lists them (a split bag: every finished file), without one (killed
    before its first split) its one .mcap file."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise LogError(f'{path}: no such bag directory or .mcap file')
    meta = path / METADATA_FILE
    if meta.is_file():
        try:
            names = yaml.safe_load(meta.read_text())['rosbag2_bagfile_information'][
                'relative_file_paths']
        except (yaml.YAMLError, OSError, KeyError, TypeError) as exc:
            raise LogError(f'{meta}: not a rosbag2 metadata file ({exc!r})') from None
        if not names:
            raise LogError(f'{meta}: lists no files')
        found = [path / PurePath(name).name for name in names]
        for file in found:
            if not file.is_file():
                raise LogError(f'{path}: {file.name}, listed in {METADATA_FILE}, is missing')
        return found
    found = mcap_files(path)  # killed before its first split or its close: one file
    if len(found) != 1:
        raise LogError(f'{path}: no {METADATA_FILE} and {len(found)} .mcap files; expected a '
                       'run log bag directory')
    return found


def resolve(path: Path) -> Path:
    """The MCAP file of a one-file run log given as a bag directory or as the file itself."""
    files = bag_files(path)
    if len(files) != 1:
        raise LogError(f'{path}: a split bag of {len(files)} files; read it with bag_files')
    return files[0]
