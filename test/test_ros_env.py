"""The ROS domain claims: no two processes on this machine (nor two nodes of one) share one."""
import subprocess
import sys

from tethernet_ros.rehearsal.ros_env import DOMAIN_ID_MAX, claim_domain_id

HOLD = ('import sys; from tethernet_ros.rehearsal.ros_env import claim_domain_id; '
        'print(claim_domain_id(int(sys.argv[1])), flush=True); sys.stdin.read()')


def test_claims_of_one_process_differ_and_stay_in_range():
    start = 4000
    claims = [claim_domain_id(start) for _ in range(5)]
    assert len(set(claims)) == 5
    assert all(1 <= d <= DOMAIN_ID_MAX for d in claims)


def test_a_domain_another_process_holds_is_not_claimed_until_it_exits():
    start = 7000
    holder = subprocess.Popen([sys.executable, '-c', HOLD, str(start)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        held = int(holder.stdout.readline())
        assert claim_domain_id(start) != held
    finally:
        holder.stdin.close()
        holder.wait(30)
    assert claim_domain_id(held - 1) == held  # released with the process


def test_a_released_domain_can_be_claimed_by_another_process():
    """A suite gives each node's domain back when the node stops (release_domain_id)."""
    from tethernet_ros.rehearsal.ros_env import release_domain_id
    mine = claim_domain_id(9000)
    release_domain_id(mine)
    holder = subprocess.Popen([sys.executable, '-c', HOLD, str(mine - 1)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert int(holder.stdout.readline()) == mine
    finally:
        holder.stdin.close()
        holder.wait(30)
