"""One way from a node list (`demo_graph.NodeSpec`s) to a ROS 2 launch description, for every
launch file of the package: each argument with its description (`ros2 launch -s`), each node with
its parameter file, parameters, arguments, namespace, remaps, enclave, condition (Jazzy's
`EqualsSubstitution`, not the deprecated `LaunchConfigurationEquals`) and respawn, the graph's
environment (the shipped Fast DDS profile, MUJOCO_GL=egl). `launch` is imported when called
(machines without ros2 launch import this module too)."""

from __future__ import annotations

from collections.abc import Callable

from .demo_graph import NodeSpec, graph_environment


def launch_description(arguments: dict[str, tuple[str, str]],
                       graph: Callable[[dict], list[NodeSpec]]):
    """DeclareLaunchArgument for each of `arguments` (name -> (default, description)), then a
    Node for each spec of `graph(values)`, where values maps each argument to its
    LaunchConfiguration."""
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    values = {name: LaunchConfiguration(name) for name in arguments}
    env = graph_environment()  # Kinect frames through shared memory, headless rendering
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, (default, description) in arguments.items()]
        + [
            Node(
                package=spec.package,
                executable=spec.executable,
                name=spec.name,
                namespace=spec.namespace,
                parameters=[spec.params_file, spec.parameters] if spec.params_file
                else [spec.parameters],
                arguments=list(spec.arguments),
                ros_arguments=["--enclave", spec.enclave],  # SROS2 (security_policy)
                remappings=[(ours, list(theirs) if isinstance(theirs, (list, tuple)) else theirs)
                            for ours, theirs in spec.remaps],
                output="screen",
                additional_env=env,
                condition=_condition(spec),
                respawn=spec.respawn_delay_s is not None,
                respawn_delay=spec.respawn_delay_s or 0.0,
            )
            for spec in graph(values)
        ]
    )


def _condition(spec: NodeSpec):
    """The launch condition of `spec.when` (argument == value) or `spec.unless` (argument !=
    value); None: the node always starts."""
    from launch.conditions import IfCondition
    from launch.substitutions import (
        EqualsSubstitution,
        LaunchConfiguration,
        NotEqualsSubstitution,
    )

    if spec.when:  # NodeSpec refuses both
        name, value = spec.when
        return IfCondition(EqualsSubstitution(LaunchConfiguration(name), value))
    if spec.unless:
        name, value = spec.unless
        return IfCondition(NotEqualsSubstitution(LaunchConfiguration(name), value))
    return None
