"""Run logs: rosbag2 bag directories of ROS 2 MCAP files, that survive a crash.

A log is the directory `<name>/` holding `<name>_0.mcap` (split: `<name>_1.mcap`, ...) and
rosbag2's `metadata.yaml`, written at each split and when closed (logs/bag.py; after a crash
`tethernet log recover` writes it). Profile `ros2`, schemas `ros2msg` with the full
concatenated definitions, messages `cdr` (rclpy's serialisation), channel metadata
`offered_qos_profiles` and `topic_type_hash` as rosbag2 sets them. Chunks are
zstd-compressed and closed when they reach `chunk_bytes` (of message data) or when `flush_s`
of wall time has passed, and a closed chunk goes to the file at once (the writer's flush), so
a SIGKILL loses at most the open chunk; `close()` (SIGINT, SIGTERM, divergence, end of run)
writes the summary, the index and metadata.yaml.
The run's configuration, package version and seed are the metadata record `tethernet_run`,
so a run can be re-simulated from its log alone.
"""
from __future__ import annotations

import json
import time
from datetime import datetime, timezone
from pathlib import Path

from mcap.writer import CompressionType, IndexType, Writer

from tethernet_ros import __version__
from tethernet_ros.config import Config, dump_params_file
from tethernet_ros.logs.bag import (
    OFFERED_QOS_YAML,
    create_bag,
    file_metadata,
    mcap_path,
    write_metadata,
)
from tethernet_ros.logs.schema import definition, type_hash

METADATA_RUN = 'tethernet_run'
METADATA_RESULT = 'tethernet_result'


def log_path(directory: Path) -> Path:
    """A new bag directory name in `directory` that sorts by (UTC) time."""
    directory.mkdir(parents=True, exist_ok=True)
    stamp = datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%S_%fZ')
    return directory / f'tethernet_{stamp}'


class RunLog:
    """Writes serialised ROS messages to a new bag directory `bag` (refused if it exists);
    `path` is its first MCAP file, `files` every file so far. A context manager.

    A bag splits as rosbag2 splits one: before a message whose time is more than
    `max_bag_duration_s` after the current file's first message, or once the file's finished
    chunks reach `max_bag_size_mb` (0: never; None: the config's log.*). The finished file is
    closed completely (metadata records, summary, index) and metadata.yaml rewritten to list
    every finished file before the next file opens; each file carries the `tethernet_run`
    record, the last one the result. Nothing is kept per message across the run; mcap's
    writer keeps an index entry per chunk of the open file (a few KiB each), dropped when the
    file closes, so a long run's bag should split."""

    def __init__(self, bag: Path, cfg: Config, *, source: str, chunk_bytes: int = 256 * 1024,
                 flush_s: float = 1.0, max_bag_duration_s: float | None = None,
                 max_bag_size_mb: float | None = None):
        self.bag = Path(bag)
        self.path = create_bag(self.bag)
        self._run_record = {'config_yaml': dump_params_file(cfg), 'package_version': __version__,
                            'seed': str(cfg.run.seed), 'source': source}
        duration_s = cfg.log.max_bag_duration_s if max_bag_duration_s is None \
            else max_bag_duration_s
        size_mb = cfg.log.max_bag_size_mb if max_bag_size_mb is None else max_bag_size_mb
        self._max_duration_ns = int(round(duration_s * 1e9))
        self._max_bytes = int(round(size_mb * 1e6))
        self._chunk_bytes = chunk_bytes
        self._flush_s = flush_s
        self.files: list[Path] = []
        self._per_file: list[dict] = []  # bag.file_metadata of each finished file
        self.counts: dict[str, int] = {}
        self.bytes_written = 0
        self.closed = False
        self._open(self.path)

    def _open(self, path: Path) -> None:
        """Start the MCAP file `path`: header, the run's record; no schema or channel yet."""
        self.files.append(path)
        self._file = path.open('wb')
        # chunks closed here (write), not by mcap's writer: its own close leaves the chunk
        # in memory until the next one
        self._writer = Writer(self._file, chunk_size=2**62,
                              compression=CompressionType.ZSTD,
                              index_types=IndexType.CHUNK | IndexType.MESSAGE
                              | IndexType.METADATA)
        self._writer.start(profile='ros2', library=f'tethernet_ros {__version__}')
        self._writer.add_metadata(METADATA_RUN, self._run_record)
        self._last_flush = time.monotonic()
        self._open_bytes = 0
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._file_start_ns: int | None = None

    def _finish(self, result: dict | None = None) -> None:
        """Close the current file completely: the result (if any), summary and index."""
        if result is not None:
            self._writer.add_metadata(METADATA_RESULT, {'json': json.dumps(result)})
        self._writer.finish()
        self._file.close()
        self._per_file.append(file_metadata(self.files[-1]))

    def _should_split(self, time_ns: int) -> bool:
        if self._file_start_ns is None:
            return False
        return ((self._max_duration_ns > 0
                 and time_ns - self._file_start_ns > self._max_duration_ns)
                or (self._max_bytes > 0 and self._file.tell() >= self._max_bytes))

    def _split(self) -> None:
        self._finish()
        # every finished file, readable if the run dies now; each file's summary read once
        write_metadata(self.files, self._per_file)
        self._open(mcap_path(self.bag, len(self.files)))

    def _channel(self, topic: str, type_name: str) -> int:
        if topic not in self._channels:
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding='ros2msg', data=definition(type_name).encode())
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding='cdr', schema_id=self._schemas[type_name],
                metadata={'offered_qos_profiles': OFFERED_QOS_YAML,
                          'topic_type_hash': type_hash(type_name)})
            self.counts.setdefault(topic, 0)
        return self._channels[topic]

    def write(self, topic: str, type_name: str, data: bytes, time_ns: int) -> None:
        """One serialised message, stamped with simulated time (ns)."""
        if self._should_split(time_ns):
            self._split()
        if self._file_start_ns is None:
            self._file_start_ns = time_ns
        self._writer.add_message(channel_id=self._channel(topic, type_name), log_time=time_ns,
                                 data=data, publish_time=time_ns)
        self.counts[topic] += 1
        self.bytes_written += len(data)
        self._open_bytes += len(data)
        now = time.monotonic()
        if self._open_bytes >= self._chunk_bytes or now - self._last_flush >= self._flush_s:
            self._writer.flush()  # the chunk compressed, indexed, written to the file
            self._last_flush = now
            self._open_bytes = 0

    def close(self, result: dict | None = None) -> None:
        """Write the result metadata (if any), the summary, the index and the bag's
        metadata.yaml. Idempotent."""
        if self.closed:
            return
        self._finish(result)
        write_metadata(self.files, self._per_file)
        self.closed = True

    def __enter__(self) -> RunLog:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
