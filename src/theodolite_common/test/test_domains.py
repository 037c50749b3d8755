"""Domain ids for one run after another in one process: never the one just given back."""

from __future__ import annotations

from theodolite_common import isolation


def test_a_domain_given_back_is_not_the_next_one_claimed():
    got = []
    for _ in range(3):
        env: dict = {}
        domain = isolation.claim_domain(env)
        assert env["ROS_DOMAIN_ID"] == str(domain)
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        isolation.release_domain(domain)
        got.append(domain)
    assert len(set(got)) == 3, got


def test_a_held_domain_is_not_claimed_again():
    a = isolation.claim_domain({})
    b = isolation.claim_domain({})
    try:
        assert a != b
    finally:
        isolation.release_domain(a)
        isolation.release_domain(b)
