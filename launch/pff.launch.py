"""Start the three pff_ros nodes with config/pff_ros.yaml.

    ros2 launch pff_ros pff.launch.py [device:=microcilia] [part:=chip_4x2mm] [parts:=1]
                                      [family:=auto] [use_sim_time:=false]

``device`` and ``part`` go to every node that takes them, ``parts`` to the array,
``family`` to the planner (``batch`` for many parts).  With ``use_sim_time:=true`` the
array publishes /clock (``publish_clock``) and the planner and the field compiler run on
it.  Discovery stays on this machine unless ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("pff_ros"), "config", "pff_ros.yaml")
    device = LaunchConfiguration("device")
    part = LaunchConfiguration("part")
    sim = LaunchConfiguration("use_sim_time")
    sim_bool = PythonExpression(["'", sim, "'.lower() in ('true', '1', 'yes')"])
    return LaunchDescription([
        DeclareLaunchArgument("device", default_value="microcilia", description="device profile"),
        DeclareLaunchArgument("part", default_value="chip_4x2mm", description="library part"),
        DeclareLaunchArgument("parts", default_value="1", description="parts on the array"),
        DeclareLaunchArgument("family", default_value="auto", description="planner family"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="run the planner and compiler on the array's /clock"),
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE",
                               os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")),
        Node(package="pff_ros", executable="array_sim_node", name="pff_array", output="screen",
             parameters=[params, {"device": device, "part.name": part,
                                  "parts": LaunchConfiguration("parts"),
                                  "publish_clock": sim_bool}]),
        Node(package="pff_ros", executable="field_compiler_node", name="pff_field_compiler",
             output="screen", parameters=[params, {"device": device, "use_sim_time": sim_bool}]),
        Node(package="pff_ros", executable="planner_node", name="pff_planner", output="screen",
             parameters=[params, {"device": device, "part.name": part,
                                  "family": LaunchConfiguration("family"),
                                  "use_sim_time": sim_bool}]),
    ])
