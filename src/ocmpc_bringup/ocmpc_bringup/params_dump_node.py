"""`ros2 run ocmpc_bringup params_dump --out params.yaml [node ...]`: the parameters of running
nodes as a `--params-file`, each under its description as a comment (what `ros2 param dump`
writes, plus the documentation). Default: every node in the ROS domain but this one. The shipped
config/sim.yaml and config/cell.yaml began as such a dump of the demo graph.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import rclpy
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from .params_file import IMPLICIT, QOS_PREFIX, Parameter, render


def call_service(node: Node, srv_type, name: str, request, timeout_s: float):
    client = node.create_client(srv_type, name)
    try:
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise TimeoutError(f"no service {name} within {timeout_s:.0f} s")
        future = client.call_async(request)
        executor = node.executor  # the caller's, where the node has one (a test's probe)
        if executor is None:
            executor = SingleThreadedExecutor(context=node.context)
            executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not future.done():
            raise TimeoutError(f"no reply from {name} within {timeout_s:.0f} s")
        return future.result()
    finally:
        node.destroy_client(client)


def node_parameters(node: Node, target: str, timeout_s: float = 10.0) -> list[Parameter]:
    """`target`'s parameters (fully qualified name) with values and descriptions, in the order
    it lists them; rclpy's own and QoS overrides left out."""
    names = [n for n in call_service(node, ListParameters, f"{target}/list_parameters",
                              ListParameters.Request(), timeout_s).result.names
             if n not in IMPLICIT and not n.startswith(QOS_PREFIX)]
    values = call_service(node, GetParameters, f"{target}/get_parameters",
                   GetParameters.Request(names=names), timeout_s).values
    described = call_service(node, DescribeParameters, f"{target}/describe_parameters",
                      DescribeParameters.Request(names=names), timeout_s).descriptors
    return [Parameter(n, parameter_value_to_python(v), d.description)
            for n, v, d in zip(names, values, described)]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    parser = argparse.ArgumentParser(prog="params_dump", description=__doc__.split("\n\n")[0])
    parser.add_argument("nodes", nargs="*", help="node names, e.g. planner or /cell_a/planner "
                        "(default: every node found)")
    parser.add_argument("--out", type=Path, required=True, help="the YAML file to write")
    parser.add_argument("--wait", type=float, default=5.0,
                        help="seconds to discover nodes when none are named (default 5)")
    args = parser.parse_args(argv[:len(argv) - len(ros_args)])
    rclpy.init(args=["params_dump", *ros_args])
    node = Node("params_dump")
    try:
        targets = [n if n.startswith("/") else f"/{n}" for n in args.nodes]
        if not targets:
            end = time.monotonic() + args.wait
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.1)
            targets = sorted(f"{ns.rstrip('/')}/{n}" for n, ns in
                             node.get_node_names_and_namespaces() if n != "params_dump")
        if not targets:
            print("params_dump: no nodes found in this ROS domain", file=sys.stderr)
            return 1
        try:
            sections = {t.rsplit("/", 1)[-1]: node_parameters(node, t) for t in targets}
        except TimeoutError as exc:
            print(f"params_dump: nothing written: {exc}", file=sys.stderr)
            return 1
        args.out.write_text(render(sections, f"ros2 run ocmpc_bringup params_dump of "
                                             f"{', '.join(targets)}"))
        print(f"wrote {sum(map(len, sections.values()))} parameters of {len(sections)} node(s) "
              f"to {args.out}")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
