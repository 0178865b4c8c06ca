"""A node stopped while its worker is still busy (a long plan) exits with its code, not an abort."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

pytest.importorskip("rclpy")

BUSY_NODE = textwrap.dedent('''
    import sys, time
    import torch
    from rclpy.node import Node
    from gpnet_ros.core.latest_worker import LatestWorker
    from gpnet_ros.nodes.node_runner import run_node

    class Busy(Node):
        """A worker in torch code for 60 s, as grasp_server's during a long plan."""
        def __init__(self):
            super().__init__("busy_node")
            self.worker = LatestWorker(self._work, name="busy-worker")
            self.worker.submit(None)

        def _work(self, _):
            a = torch.randn(200, 200)
            print("working", flush=True)
            end = time.monotonic() + 60
            while time.monotonic() < end:
                a = torch.tanh(a @ a)

        def destroy_node(self):
            self.worker.stop(timeout=1.0)
            super().destroy_node()

    sys.exit(run_node(Busy))
''')


def test_a_node_stopped_during_a_long_job_exits_cleanly(tmp_path, ros_domain):
    """Without the busy-thread exit the interpreter tore torch down under the running worker:
    "terminate called without an active exception", exit code 134 (seen on grasp_server stopped
    during an 18.8 s plan)."""
    script = tmp_path / "busy_node.py"
    script.write_text(BUSY_NODE)
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "working"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert "still running at exit: busy-worker" in err and "terminate called" not in err
