"""The bridge's claim on its domain's arm, as plain values (the graph tests that start bridges
are in tests/faults/test_two_graphs.py)."""
from panda_bridge.domain_guard import Claim


def test_a_claim_reads_back_what_it_wrote_and_anything_else_is_not_a_claim():
    c = Claim(1797457531935438631, 'vm', 9487)
    assert Claim.parse(c.text()) == c
    for text in ('', 'vm 9487', 'vm pid 123', 'vm 9487 soon', 'a b c d'):
        assert Claim.parse(text) is None, text


def test_the_earlier_of_two_claims_keeps_the_arm_whatever_the_host_or_pid():
    early, late = Claim(100, 'zeta', 99999), Claim(101, 'alpha', 1)
    assert early < late and min(late, early) is early
    # two bridges stamped in the same nanosecond still have an order, the same on both sides
    a, b = Claim(100, 'vm', 10), Claim(100, 'vm', 11)
    assert (a < b) != (b < a)
