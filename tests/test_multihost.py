"""Three hosts on one machine (network namespaces): the compute PC's site router and
recorder, a sensor PC and the robot, each with its own edge router and buffer recorder,
every service started from the topology by ``netrobot up`` with the configs ``netrobot
deploy`` renders (mutual TLS, passwords, the robot's ACL). The robot's cable is pulled for
30 s and put back. Skips cleanly where namespaces cannot be made (not root, no iproute2)."""

import os
import shutil
import subprocess

import pytest

from netrobot.deploy.multihost import run_link_cut


def _namespaces_work() -> bool:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    name = f"nrprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True).returncode == 0
    if made:
        subprocess.run(["ip", "netns", "del", name], capture_output=True)
    return made


pytestmark = pytest.mark.skipif(not _namespaces_work(),
                                reason="network namespaces need root and iproute2 here")


def test_a_cut_robot_link_recovers_and_the_buffers_keep_every_sample(tmp_path):
    result = run_link_cut(tmp_path, cut_host="robot", cut_s=30.0, secure=True)
    # the robot executes actions sent after the link came back
    assert result.recovery_s is not None and result.recovery_s < 10.0, result
    # nothing crashed: every supervisor stopped cleanly, no service exited on its own
    assert result.exit_codes == {"compute": 0, "sensors": 0, "robot": 0}
    assert result.crashed == []
    # the central recording misses what the robot published while cut off (its state at
    # 10 Hz for 30 s), the robot's buffer has it: merged, nothing is missing
    assert result.central_missing >= 200, result
    assert result.lost_samples == 0, result
