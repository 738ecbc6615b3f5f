"""ROS domains claimed with lock files: two graphs started on one machine never share one."""

import os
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
