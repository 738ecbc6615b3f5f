"""ROS domains claimed with lock files: two graphs started on one machine never share one."""

import os
import signal
import subprocess
import sys

import pytest

from ocmpc_bringup.process_graph import DomainInUse, claim_ros_domain, release_ros_domain

CHILD = ("import time; from ocmpc_bringup.process_graph import claim_ros_domain; "
         "print(claim_ros_domain(), flush=True); time.sleep(60)")


def test_a_domain_another_process_holds_is_never_handed_out_and_frees_with_it():
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}  # these sources, as pytest's
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True,
                             env=env)
    mine: set[int] = set()
    try:
        held = int(child.stdout.readline())
        with pytest.raises(DomainInUse, match=f"ROS domain {held} is held"):
            claim_ros_domain(held)
        mine = {claim_ros_domain() for _ in range(30)}
        assert held not in mine and len(mine) == 30  # and none handed out twice
    finally:
        child.kill()
        child.wait()
        for d in mine:
            release_ros_domain(d)
    assert claim_ros_domain(held) == held  # the lock went with the process
    release_ros_domain(held)


GRAPH_PARENT = ("import sys, time; from ocmpc_bringup.process_graph import ProcessGraph\n"
                "with ProcessGraph(sys.argv[1]) as g:\n"
                "    p = g.start('sim_bridge', 'ocmpc_sim_bridge', 'sim_bridge',\n"
                "                ros_args=['-p', 'camera:=model', '-p', 'noise:=none'])\n"
                "    print(p.pid, flush=True); time.sleep(120)\n")


def test_a_graph_whose_process_is_terminated_still_reaps_its_nodes(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    parent = subprocess.Popen([sys.executable, "-c", GRAPH_PARENT, str(tmp_path)],
                              stdout=subprocess.PIPE, text=True, env=env)
    node = None
    try:
        node = int(parent.stdout.readline())
        os.kill(node, 0)  # running
        parent.terminate()  # SIGTERM, as a timeout or `kill` sends
        assert parent.wait(timeout=30) == 128 + 15
        with pytest.raises(ProcessLookupError):
            os.kill(node, 0)  # the node went with the graph (reaped: not even a zombie)
    finally:
        parent.kill()
        parent.wait()
        if node is not None:  # should this test fail, leave nothing running
            try:
                os.killpg(node, signal.SIGKILL)
            except ProcessLookupError:
                pass
