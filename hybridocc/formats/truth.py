"""The directory of a ground truth: ``buffers.exr`` (the layers of a render), ``truth_extra.exr``
(unshadowed, stderr), ``final.png`` and ``manifest.json`` (docs/truth.md), published whole
(:func:`hybridocc.formats.manifest.run_folder`)."""
from ..io import DEFAULT_EXPOSURE_EV, preview_description, preview_srgb, write_exr, write_json, write_png
from ..pipeline import LAYERS, OUTPUT_FORMAT_VERSION
from ..truth import EXTRA_LAYERS
from .manifest import EXR_NAME, MANIFEST_NAME, PNG_NAME, TRUTH_EXTRA_NAME, build_manifest, run_folder

__all__ = ["EXTRA_EXR_NAME", "build_truth_manifest", "write_truth"]


EXTRA_EXR_NAME = TRUTH_EXTRA_NAME


def build_truth_manifest(result):
    """The manifest of a :class:`~hybridocc.truth.TruthResult` as a JSON-ready dict (like a render's,
    plus the ``truth`` statistics and the embreex version)."""
    manifest = build_manifest(result, format="hybridocc-truth", layers=LAYERS + EXTRA_LAYERS,
                              extra_versions=("embreex",))
    manifest["truth"] = dict(result.stats)
    return manifest


def write_truth(result, out_dir, *, png=True, exposure=DEFAULT_EXPOSURE_EV):
    """Write ``buffers.exr`` (the LAYERS of a render), ``truth_extra.exr`` (unshadowed,
    stderr), ``final.png`` (preview at ``exposure`` EV, :func:`~hybridocc.io.preview_srgb`) and
    ``manifest.json`` into ``out_dir``, published whole (a user's own files in it stay).

    Returns the manifest dict.
    """
    manifest = build_truth_manifest(result)
    manifest["preview"] = preview_description(exposure)
    meta = {"hybridocc.output_format_version": str(OUTPUT_FORMAT_VERSION), "hybridocc.truth_level": result.settings.level}
    with run_folder(out_dir) as staging:
        write_exr(staging.path(EXR_NAME), {name: result.buffers[name] for name in LAYERS}, metadata=meta)
        write_exr(staging.path(EXTRA_EXR_NAME), {name: result.buffers[name] for name in EXTRA_LAYERS}, metadata=meta)
        if png:
            write_png(staging.path(PNG_NAME), preview_srgb(result.buffers["final"], exposure))
        write_json(staging.path(MANIFEST_NAME), manifest)
    return manifest
