"""A Foxglove live view: a foxglove-sdk WebSocket server streaming the net as it flies.

Channels (advertised to Foxglove as usual; log times are simulated time in ns, and the
server's clock follows it):
- `/tethernet/scene`: foxglove.SceneUpdate (protobuf, live/scene.py);
- `/tethernet/metrics`: JSON, the deployment metrics by name (null where not finite);
- `/tethernet/blocks`: JSON, the blocks' positions (m), speeds (m/s) and towing tensions (N);
- `/tethernet/transforms`: foxglove.FrameTransforms, `launcher` to the body frames `target`
  and `chaser`, so the 3D panel can follow the target (its display frame set to `target`).
Nothing is built or encoded while no client subscribes to a channel.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import foxglove
import numpy as np
from foxglove import messages as fm
from foxglove.channels import FrameTransformsChannel

from tethernet_ros.live.scene import FRAME, NetScene

SCENE_TOPIC = '/tethernet/scene'
METRICS_TOPIC = '/tethernet/metrics'
BLOCKS_TOPIC = '/tethernet/blocks'
TRANSFORMS_TOPIC = '/tethernet/transforms'
_NUMBERS = {'type': 'object', 'additionalProperties': {'type': ['number', 'null']}}
_BLOCKS = {'type': 'object', 'properties': {
    'position_m': {'type': 'array', 'items': {'type': 'array', 'items': {'type': 'number'}}},
    'speed_mps': {'type': 'array', 'items': {'type': 'number'}},
    'towing_tension_n': {'type': 'array', 'items': {'type': 'number'}}}}


def _ns(time_s: float) -> int:
    return int(round(time_s * 1e9))


class FoxgloveStreamer:
    """Serves the live view on `host`:`port` (port 0: any free port, see `port`) from
    construction until `close()`. `set_net` once per net, then `publish` every frame."""

    def __init__(self, host: str = '127.0.0.1', port: int = 8765):
        self._context = foxglove.Context()
        self._server = foxglove.start_server(
            name='tethernet_ros', host=host, port=port, context=self._context,
            capabilities=[foxglove.Capability.Time])
        self._scene_channel = foxglove.Channel(
            SCENE_TOPIC, schema=fm.SceneUpdate.get_schema(), message_encoding='protobuf',
            context=self._context)
        self._metrics_channel = foxglove.Channel(METRICS_TOPIC, schema=_NUMBERS,
                                                 context=self._context)
        self._blocks_channel = foxglove.Channel(BLOCKS_TOPIC, schema=_BLOCKS,
                                                context=self._context)
        self._transforms_channel = FrameTransformsChannel(TRANSFORMS_TOPIC,
                                                          context=self._context)
        self._scene: NetScene | None = None
        self.closed = False

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self._server.port

    def set_net(self, elem_i: np.ndarray, elem_j: np.ndarray, elem_kind: np.ndarray,
                block_nodes: np.ndarray, boxes: np.ndarray | None = None, *,
                tension_scale_n: float = 10.0) -> None:
        """The net (and target boxes) the next scenes draw (see NetScene)."""
        self._scene = NetScene(elem_i, elem_j, elem_kind, block_nodes, boxes,
                               tension_scale_n=tension_scale_n)

    def set_time(self, time_s: float) -> None:
        """Move the server's clock to simulated time `time_s` (also between scenes: the
        scene's rate drops while the net is asleep, the clock's does not)."""
        self._server.broadcast_time(_ns(time_s))

    def publish(self, time_s: float, x: np.ndarray, tension: np.ndarray,
                target_state: np.ndarray | None = None, *,
                closing_line: np.ndarray | None = None,
                lines: Sequence[np.ndarray] = ()) -> bool:
        """One scene at simulated time `time_s`: node positions (n, 3) m, element tensions
        (e,) N, target state; also moves the server's clock. True if a client got it."""
        if self._scene is None:
            raise RuntimeError('FoxgloveStreamer.publish before set_net')
        self.set_time(time_s)
        if not self._scene_channel.has_sinks():
            return False
        self._scene_channel.log(self._scene.encode(time_s, x, tension, target_state,
                                                   closing_line=closing_line, lines=lines),
                                log_time=_ns(time_s))
        return True

    def publish_metrics(self, time_s: float, values: dict[str, float]) -> bool:
        """Metrics by name at simulated time `time_s`. True if a client got them."""
        if not self._metrics_channel.has_sinks():
            return False
        self._metrics_channel.log({k: (float(v) if math.isfinite(v) else None)
                                   for k, v in values.items()}, log_time=_ns(time_s))
        return True

    def publish_blocks(self, time_s: float, position_m: np.ndarray, speed_mps: np.ndarray,
                       towing_tension_n: np.ndarray) -> bool:
        """The blocks' state, (b, 3), (b,) and (b,) arrays. True if a client got it."""
        if not self._blocks_channel.has_sinks():
            return False
        self._blocks_channel.log({'position_m': np.asarray(position_m).tolist(),
                                  'speed_mps': np.asarray(speed_mps).tolist(),
                                  'towing_tension_n': np.asarray(towing_tension_n).tolist()},
                                 log_time=_ns(time_s))
        return True

    def publish_transforms(self, time_s: float, frames: Sequence[tuple[str, np.ndarray]]
                           ) -> bool:
        """Each (child frame, pose (7,): position m, quaternion x y z w) as a transform from
        `launcher`, at simulated time `time_s`. True if a client got them."""
        if not self._transforms_channel.has_sinks():
            return False
        sec, nsec = divmod(_ns(time_s), 1_000_000_000)
        stamp = fm.Timestamp(sec=sec, nsec=nsec)
        self._transforms_channel.log(fm.FrameTransforms(transforms=[fm.FrameTransform(
            timestamp=stamp, parent_frame_id=FRAME, child_frame_id=child,
            translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
            rotation=fm.Quaternion(x=float(p[3]), y=float(p[4]), z=float(p[5]), w=float(p[6])))
            for child, p in frames]), log_time=_ns(time_s))
        return True

    def close(self) -> None:
        """Stop the server and close the channels. Idempotent."""
        if self.closed:
            return
        for channel in (self._scene_channel, self._metrics_channel, self._blocks_channel,
                        self._transforms_channel):
            channel.close()
        self._server.stop()
        self.closed = True

    def __enter__(self) -> FoxgloveStreamer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
