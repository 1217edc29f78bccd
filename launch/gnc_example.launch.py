"""Native Jazzy: `ros2 launch tethernet_ros gnc_example.launch.py [params_file:=...]`.

capture_node with the built-in detumble controller off, beside the example GNC node
`tethernet_gnc_example`, both in real time; call `/tethernet_capture/launch` to start
(docs/gnc.md, "The example GNC node"). Replace the second Node with your own controller.
(Not runnable from the PyPI wheels: they ship no launch.)
"""
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription


def generate_launch_description():
    """capture_node (detumble off) and the example GNC node."""
    share = FindPackageShare('tethernet_ros')
    params = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file',
                              default_value=PathJoinSubstitution(
                                  [share, 'config', 'default.yaml']),
                              description='ROS 2 params file of the capture node'),
        Node(package='tethernet_ros', executable='capture_node', name='tethernet_capture',
             parameters=[params, {'detumble.enabled': False, 'solver.duration_s': 60.0}],
             output='screen'),
        Node(package='tethernet_ros', executable='tethernet_gnc_example', output='screen'),
    ])
