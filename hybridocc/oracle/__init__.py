"""The oracle's tools for GPU implementations: comparators (:mod:`.compare`), bit verification of
manifests (:mod:`.reproducibility`), reference fixtures and assertions (:mod:`.testing`) and the
pytest plugin (:mod:`.pytest_plugin`).  docs/oracle.md is their contract."""
