"""lost_reason: when has the node serving a topic died or restarted? (GIDs, late node names,
a dead process's endpoints lingering until their lease expires)."""
from __future__ import annotations

from gpnet_ros.ros.endpoint_watch import Endpoint, lost_reason

UNKNOWN = "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_"
A, B = Endpoint(b"a", "/grasp_server"), Endpoint(b"b", "/grasp_server")
RECORDER = Endpoint(b"r", "/recorder")


def test_same_endpoints_or_a_new_node_of_another_name_is_no_loss():
    assert lost_reason({A}, {A}) == ""
    assert lost_reason({A}, {A, RECORDER}) == ""


def test_a_vanished_node_went_away_and_a_new_process_of_its_name_restarted():
    assert lost_reason({A}, set()) == "/grasp_server went away"
    assert lost_reason({A}, {RECORDER}) == "/grasp_server went away"
    assert lost_reason({A}, {A, B}) == "/grasp_server restarted"   # the old one's lease still runs
    assert lost_reason({A}, {B}) == "/grasp_server restarted"


def test_endpoints_whose_node_name_came_late_count_as_seen_at_the_start():
    late_b = Endpoint(b"b", UNKNOWN)
    assert lost_reason({A, late_b}, {A, B}) == ""    # b got its name: not a new process
    assert lost_reason({A, late_b}, {B}) == ""       # the dead one's lease ran out; b lives on
    assert lost_reason({late_b}, set()) == ""        # nothing named was watched
