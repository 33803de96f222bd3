"""The chisel_virtual_model tests' DDS domain: their own, claimed before any node starts."""

from chisel_common.testing import claim_dds_domain

claim_dds_domain()  # this suite's own DDS domain, before any node starts
