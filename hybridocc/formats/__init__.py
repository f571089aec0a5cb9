"""Output directories: one manifest builder (:mod:`.manifest`) and the directories of a render,
a truth, an animation and an export, each written all or nothing (docs/output_format.md)."""
