"""Public home of the reference fixtures and assertions for GPU test suites (docs/oracle.md):
``hybridocc.testing.assert_matches_reference`` and friends, implemented in
:mod:`hybridocc.oracle.testing`."""
from .oracle.testing import (CONFIGURATIONS, Configuration, Reference, ReferenceMismatch, assert_matches_reference,
                             configuration, reference, reference_from_store, write_artifacts)

__all__ = ["CONFIGURATIONS", "Configuration", "configuration", "Reference", "reference", "ReferenceMismatch",
           "assert_matches_reference", "write_artifacts", "reference_from_store"]
