"""The ROS interface of capture_node, by name: node, topics, services, markers, metrics.

The one place these names are written. ROS-free: the node, the log export and reader, the
plots, the mission and the tests all read them from here. Topic and service names starting
with `~` are relative to the node (`~/metrics` resolves to `/tethernet_capture/metrics`);
`<k>` stands for a block number, 1 to 10.
"""
from __future__ import annotations

NODE_NAME = 'tethernet_capture'
NODE_NAMESPACE = f'/{NODE_NAME}'
FRAME_ID = 'launcher'  # every marker and pose is in this frame
TARGET_FRAME = 'target'  # the target's body frame (origin at its centre of mass)
CHASER_FRAME = 'chaser'  # the chaser's body frame (origin at its centre of mass)
WRENCH_FRAMES = (FRAME_ID, CHASER_FRAME)  # frame ids a wrench command may carry

CLOCK = '/clock'
NET_MARKERS = '~/net_markers'
BLOCK_POSES = '~/blocks/poses'
BLOCK_ODOM = '~/blocks/block_<k>/odom'
BLOCK_STATE = '~/blocks/state'
METRICS = '~/metrics'
DIAGNOSTICS = '/diagnostics'
TARGET_ODOM = '~/target/odom'
CHASER_ODOM = '~/chaser/odom'
TETHER_STATE = '~/tether/state'
CLOSING_LINE_STATE = '~/closing_line/state'
CONTROL_STATE = '~/control/state'
CHASER_WRENCH = '~/chaser/wrench_cmd'   # subscribed: the user's GNC commands
WINCH_TENSION = '~/tether/winch_tension_cmd'
WINCH2_TENSION = '~/tether/winch2_tension_cmd'  # tether.attachments 2: the second winch
TARGET_RELATIVE = '~/sensors/target_relative'  # sensors.enabled only
# the example GNC node (ros/gnc_example.py): its name, its estimate and that estimate's error
# against the truth (each in its own namespace; in the capture node's bag: log.extra_topics)
GNC_EXAMPLE_NAME = 'tethernet_gnc_example'
ESTIMATE_ODOM = f'/{GNC_EXAMPLE_NAME}/estimate/target_odom'
ESTIMATE_ERROR = f'/{GNC_EXAMPLE_NAME}/estimate/error'
ESTIMATE_ERROR_NAMES = tuple(f'{part}_{axis}_{unit}' for part, unit in (
    ('attitude_error', 'rad'), ('rate_error', 'rad_s'), ('position_error', 'm'),
    ('velocity_error', 'mps')) for axis in 'xyz')

LAUNCH = '~/launch'
RESET = '~/reset'
PAUSE = '~/pause'
CLOSE = '~/close'
STEP = '~/step'
WAKE_NET = '~/wake_net'
TETHER_JOINT = 'main_tether'    # the JointState names of the two lines
TETHER2_JOINT = 'main_tether_2'  # tether.attachments 2: the second main tether's
CLOSING_LINE_JOINT = 'closing_line'

BLOCKS_RATE = ('node.blocks_rate_hz (node.asleep_blocks_rate_hz while the net is asleep, and '
               'when it falls asleep and wakes)')

# (name, type, rate, content): the topic table of docs/interface.md
TOPICS = [
    (CLOCK, 'rosgraph_msgs/msg/Clock', 'every tick (node.step_rate_hz)',
     'simulated time, every tick'),
    (NET_MARKERS, 'visualization_msgs/msg/MarkerArray', 'node.markers_rate_hz '
     '(node.asleep_markers_rate_hz while the net is asleep, and when it falls asleep and wakes)',
     'tethers (LINE_LIST by tension), nodes, blocks, target body and wings (CUBE)'),
    (BLOCK_POSES, 'geometry_msgs/msg/PoseArray', BLOCKS_RATE,
     'positions of blocks 1-10'),
    (BLOCK_ODOM, 'nav_msgs/msg/Odometry', BLOCKS_RATE,
     'position and velocity of block k'),
    (BLOCK_STATE, 'sensor_msgs/msg/JointState', BLOCKS_RATE,
     'per block: position = distance from the launcher (m), velocity = speed (m/s), '
     'effort = towing-tether tension (N)'),
    (METRICS, 'sensor_msgs/msg/JointState', 'node.metrics_rate_hz',
     'deployment and capture metrics: name[k] labels position[k]; velocity and effort '
     'NaN (not measured)'),
    (DIAGNOSTICS, 'diagnostic_msgs/msg/DiagnosticArray', 'node.diagnostics_rate_hz',
     'solver health and state; the commands received, rejected, clipped and timed out'),
    (TARGET_ODOM, 'nav_msgs/msg/Odometry', 'node.state_rate_hz',
     'target: pose in `launcher`, twist in its body frame `target` (velocity, body rates)'),
    (CHASER_ODOM, 'nav_msgs/msg/Odometry', 'node.state_rate_hz',
     'chaser: pose in `launcher`, twist in its body frame `chaser` (velocity, body rates)'),
    (TETHER_STATE, 'sensor_msgs/msg/JointState', 'node.state_rate_hz',
     f'joint `{TETHER_JOINT}`: position = paid-out length (m), velocity = its rate (m/s), '
     'effort = tension (N)'),
    (CLOSING_LINE_STATE, 'sensor_msgs/msg/JointState', 'node.state_rate_hz',
     f'joint `{CLOSING_LINE_JOINT}`: position = rest length (m), velocity = its rate (m/s), '
     'effort = tension (N)'),
    (CONTROL_STATE, 'sensor_msgs/msg/JointState', 'node.state_rate_hz',
     'with a main tether, the control in force: name[k] labels position[k]: `mode` (0 brake, '
     '1 towing, 2 detumble, 3 external), `winch_setpoint_cmd_n` and `winch_setpoint_n` (asked, '
     'applied), `tension_limit_n`, `force_cmd_{x,y,z}_n` and `force_{x,y,z}_n` (chaser force '
     'asked and applied, frame `launcher`), `max_force_n`; velocity and effort NaN'),
]
# published only when their config says so (not in every bag): the same columns
OPTIONAL_TOPICS = [
    (TARGET_RELATIVE, 'nav_msgs/msg/Odometry', 'sensors.rate_hz',
     'with sensors.enabled: the target seen from the chaser (frame `chaser`), with seeded '
     'noise, biases and latency'),
]
# (name, type, what it does): the topics the node subscribes to (docs/gnc.md, "Commands")
COMMANDS = [
    (CHASER_WRENCH, 'geometry_msgs/msg/WrenchStamped',
     f'force (N) and torque (N m) on the chaser, held until replaced; frame_id '
     f'`{FRAME_ID}` or `{CHASER_FRAME}` (body axes, rotated with the chaser)'),
    (WINCH_TENSION, 'std_msgs/msg/Float64', 'the main tether winch\'s tension setpoint (N)'),
    (WINCH2_TENSION, 'std_msgs/msg/Float64', 'tether.attachments 2: the second main tether '
     'winch\'s tension setpoint (N; refused with one tether)'),
]
# (name, type, what it does): the service table of docs/interface.md
SERVICES = [
    (LAUNCH, 'std_srvs/srv/Trigger', 'fire the launcher (state idle only)'),
    (RESET, 'std_srvs/srv/Trigger', 'rebuild the model from the current parameters'),
    (PAUSE, 'std_srvs/srv/SetBool', 'true pauses, false resumes a launched run'),
    (CLOSE, 'std_srvs/srv/Trigger', 'start reeling the closing line in now (a launched run '
     'with closing.enabled, not already closing)'),
    (STEP, 'std_srvs/srv/Trigger', 'advance node.step_periods control periods and answer '
     'when done (node.lockstep only)'),
    (WAKE_NET, 'std_srvs/srv/Trigger', 'wake the net asleep on the target (towing.net_model '
     'rigid; cause `command`)'),
]

# markers: namespace `tethernet` ids 0-2, namespace `target` ids 10 and up (body, wings),
# `closing_line` id 0 (LINE_STRIP loop), `main_tether` id 0 (LINE_LIST) and 1 (the chaser)
MARKER_NS_NET = 'tethernet'
MARKER_NS_TARGET = 'target'
MARKER_NS_CLOSING = 'closing_line'
MARKER_NS_TETHER = 'main_tether'
MARKER_TETHERS, MARKER_NODES, MARKER_BLOCKS, MARKER_TARGET_BOXES = 0, 1, 2, 10
MARKER_CLOSING_LINE, MARKER_MAIN_TETHER, MARKER_CHASER = 0, 0, 1

# `~/metrics`: name[k] labels position[k], in this order (0/1 flags, -1 for unknown times;
# momentum_along_line to target_axial_rate_deg_s, capture/detumble_outcome.py's out_of_reach,
# from the line's closing on; the last two, with towing.net_model rigid, the net asleep now and
# the share of the run's time it has been; new names go at the end: indices do not move)
METRIC_NAMES = ('launch_distance_m', 'long_side_m', 'short_side_m', 'area_m2',
                'perimeter_area_m2', 'first_contact_s', 'wrapped', 'wing_strike', 'missed',
                'target_spin_deg_s', 'peak_contact_force_n', 'closed', 'closing_tension_n',
                'tether_tension_n', 'tether_paid_out_m', 'chaser_distance_m',
                'momentum_along_line', 'momentum_along_bridle_axis', 'target_axial_rate_deg_s',
                'net_asleep', 'net_asleep_share')

# `~/control/state`: name[k] labels position[k], in this order. `mode` is the index in
# CONTROL_MODES of what commands the chaser and the winch: brake (the tether paid out against
# its brake, before the line has closed), towing (the towing schedule), detumble (the built-in
# controller), external (a GNC command holds at least one part). Forces in frame `launcher`.
CONTROL_MODES = ('brake', 'towing', 'detumble', 'external')
CONTROL_NAMES = ('mode', 'winch_setpoint_cmd_n', 'winch_setpoint_n', 'tension_limit_n',
                 'force_cmd_x_n', 'force_cmd_y_n', 'force_cmd_z_n',
                 'force_x_n', 'force_y_n', 'force_z_n', 'max_force_n')


def for_block(name: str, block: int) -> str:
    """A per-block name with `<k>` replaced by the block number (1-10)."""
    return name.replace('<k>', str(block))


def resolved(name: str, block: int | None = None) -> str:
    """The absolute name of a topic or service (`~` is the node's namespace)."""
    if block is not None:
        name = for_block(name, block)
    return NODE_NAMESPACE + name[1:] if name.startswith('~') else name


def interface_markdown() -> str:
    """The topic and service tables of docs/interface.md."""
    lines = ['| topic | type | rate | content |', '|---|---|---|---|']
    lines += [f'| `{name}` | `{kind}` | {rate} | {what} |'
              for name, kind, rate, what in TOPICS + OPTIONAL_TOPICS]
    lines += ['', '| subscribed topic | type | content |', '|---|---|---|']
    lines += [f'| `{name}` | `{kind}` | {what} |' for name, kind, what in COMMANDS]
    lines += ['', '| service | type | does |', '|---|---|---|']
    lines += [f'| `{name}` | `{kind}` | {what} |' for name, kind, what in SERVICES]
    return '\n'.join(lines) + '\n'
