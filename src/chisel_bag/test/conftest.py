"""Fixtures of the chisel_bag tests: one recorded bag shared by a test module."""

from chisel_common.testing import claim_dds_domain
import pytest

from bag_samples import write_recorded

claim_dds_domain()  # this suite's own DDS domain, before any node starts


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """A bag with both topics; returns (bag_dir, {topic: [(msg, log, publish, bytes)]})."""
    bag_dir = tmp_path_factory.mktemp('bags') / 'run'
    return bag_dir, write_recorded(bag_dir)
