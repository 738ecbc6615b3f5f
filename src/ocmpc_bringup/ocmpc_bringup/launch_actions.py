"""One way from a node list (`demo_graph.NodeSpec`s) to a ROS 2 launch description, for every
launch file of the package: each node with its parameter file, parameters, arguments, namespace,
remaps and condition, the shipped Fast DDS profile in its environment. `launch` is imported when
called (machines without ros2 launch import this module too)."""

from __future__ import annotations

from collections.abc import Callable

from .demo_graph import NodeSpec, dds_environment


def launch_description(arguments: dict[str, str], graph: Callable[[dict], list[NodeSpec]]):
    """DeclareLaunchArgument for each of `arguments` (name -> default), then a Node for each spec
    of `graph(values)`, where values maps each argument to its LaunchConfiguration."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {name: LaunchConfiguration(name) for name in arguments}
    env = dds_environment()  # Kinect frames through shared memory
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default) for name, default in arguments.items()]
        + [
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name,
                namespace=spec.namespace,
                parameters=[spec.params_file, spec.parameters] if spec.params_file
                else [spec.parameters],
                arguments=list(spec.arguments),
                remappings=[(ours, list(theirs) if isinstance(theirs, (list, tuple)) else theirs)
                            for ours, theirs in spec.remaps],
                output="screen",
                additional_env=env,
                condition=_condition(spec),
            )
            for spec in graph(values)
        ]
    )


def _condition(spec: NodeSpec):
    """The launch condition of `spec.when` (argument == value) or `spec.unless` (argument !=
    value); None: the node always starts."""
    from launch.conditions import LaunchConfigurationEquals, LaunchConfigurationNotEquals

    if spec.when:  # NodeSpec refuses both
        return LaunchConfigurationEquals(*spec.when)
    return LaunchConfigurationNotEquals(*spec.unless) if spec.unless else None
