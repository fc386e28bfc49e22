"""ipcs_bringup.processes.DomainLease: exclusive ROS domain ids, held through a lock file each."""

import fcntl

from ipcs_bringup.processes import DOMAIN_LOCK_DIR, DOMAIN_RANGE, DomainLease


def test_a_released_domain_is_not_the_next_one_leased_in_the_same_process():
    first = DomainLease()
    first.release()
    second = DomainLease()
    try:
        assert second.domain_id != first.domain_id
        assert second.domain_id in DOMAIN_RANGE
    finally:
        second.release()


def test_a_leased_domain_is_locked_for_any_other_holder_until_released():
    lease = DomainLease()
    try:
        with open(DOMAIN_LOCK_DIR / f"{lease.domain_id}.lock", "w") as other:
            try:
                fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)
                locked = False
            except BlockingIOError:
                locked = True
        assert locked
    finally:
        lease.release()
    with open(DOMAIN_LOCK_DIR / f"{lease.domain_id}.lock", "w") as other:
        fcntl.flock(other, fcntl.LOCK_EX | fcntl.LOCK_NB)    # free now: raises if not
        fcntl.flock(other, fcntl.LOCK_UN)
