"""Workspace-wide pytest setup: every run gets its own ROS domain, localhost only."""

from theodolite_common.isolation import claim_domain

DOMAIN = claim_domain()


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={DOMAIN} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
