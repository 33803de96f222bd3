"""Shared fixture of the chisel_bringup tests: SIGINT as a terminal delivers it."""

import pytest

from chisel_common import testing
from chisel_common.testing import claim_dds_domain

claim_dds_domain()  # this suite's own DDS domain, before any node starts


@pytest.fixture(scope='session', autouse=True)
def sigint_interrupts():
    """Give SIGINT Python's default handler for the run (and so its children's default).

    A command started in the background by a shell without job control
    (``nohup make test &`` in a script) inherits SIGINT ignored, and Python
    then installs no handler: the tests of what a SIGINT does would see none.
    """
    with testing.sigint_interrupts():
        yield
