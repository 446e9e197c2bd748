"""The testbed's graph for ``ros2 launch acld_bringup graph.launch.py`` (a full ROS 2 install).

The same nodes, names and parameters as ``ros2 run acld_bringup graph`` (both come from
``acld_bringup.graph_plan.graph_nodes`` and ``graph_container``), started by launch instead of the
graph's supervisor, composed in one container process by default or one process per node::

    ros2 launch acld_bringup graph.launch.py                          # lockstep, H-infinity
    ros2 launch acld_bringup graph.launch.py preset:=realtime_pd      # a preset ...
    ros2 launch acld_bringup graph.launch.py preset:=realtime_pd temperature:=35.0  # ... changed
    ros2 launch acld_bringup graph.launch.py process_per_node:=true   # one process per node

The container (``ros2 run acld_bringup compose``) reads a parameter file with a section per
node, written to a temporary directory; launch's own per-node ``parameters`` would give every
node of the process all of them.

Arguments: ``preset`` (``launch/presets/NAME.yaml`` or a path) and those of
``acld_bringup.graph.LAUNCH_ARGUMENTS`` (``ros2 launch acld_bringup graph.launch.py -s``
lists them). An argument left out takes the preset's value, else its default.

What the supervisor adds is not here: the session length (``--duration``; a launched
lockstep beam steps until it is stopped), live swaps
(``--swap``, ``--set``) and the stop order (controller off first, recorder last); stop with
Ctrl-C, which launch sends to every node at once.
"""

import tempfile
from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from acld_bringup.graph import LAUNCH_ARGUMENTS, options_from_launch_arguments
from acld_bringup.graph_plan import graph_container, graph_nodes, write_params_file


def launch_nodes(context, *args, **kwargs):
    """The graph's nodes for the arguments given (launch_ros ``Node`` actions)."""
    names = ("preset", *LAUNCH_ARGUMENTS)
    values = {name: LaunchConfiguration(name).perform(context) for name in names}
    options, base = options_from_launch_arguments(values)
    if not options.process_per_node:
        container = graph_container(options, base, until_stopped=True)
        params = write_params_file(
            Path(tempfile.mkdtemp(prefix="acld-graph-")) / "params.yaml", container.parameters
        )
        return [
            Node(
                package=container.package,
                executable=container.executable,
                arguments=list(container.arguments),
                parameters=[str(params)],
                output="screen",
            )
        ]
    return [
        Node(
            package=node.package,
            executable=node.executable,
            name=node.name,
            arguments=list(node.arguments),
            parameters=[dict(node.parameters)],
            output="screen",
        )
        for node in graph_nodes(options, base, until_stopped=True)
    ]


def generate_launch_description() -> LaunchDescription:
    arguments = [DeclareLaunchArgument("preset", default_value="", description="launch/presets/NAME.yaml")]
    arguments += [
        DeclareLaunchArgument(name, default_value="", description=f"{description} (default {default!r})")
        for name, (default, description) in LAUNCH_ARGUMENTS.items()
    ]
    return LaunchDescription([*arguments, OpaqueFunction(function=launch_nodes)])
