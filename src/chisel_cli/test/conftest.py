"""Shared paths for the chisel_bringup tests: the workspace's own config files."""

from pathlib import Path

from chisel_common.testing import claim_dds_domain

claim_dds_domain()  # this suite's own DDS domain, before any node starts

WORKSPACE = Path(__file__).resolve().parents[3]
CONFIG = WORKSPACE / 'config' / 'chisel.yaml'
SCENARIO = WORKSPACE / 'config' / 'scenarios' / 'default.yaml'
