"""The subcommands of ``hybridocc`` and their one-line help (module ``cli/NAME.py`` each)."""

COMMANDS = {
    "render": "render a scene and write buffers.exr, final.png and manifest.json",
    "export": "render and write every input and stage output a GPU implementation needs",
    "compare": "compare a candidate's buffers with a reference; exit 0 pass, 1 fail, 2 bad input",
    "animate": "render an animation: per-frame EXR and PNG, an animated GIF preview",
    "truth": "ground truth by ray casting (Embree): the probe's direct light with exact visibility",
    "sweep": "render a spec's entries into a content-addressed store, on Dask; or verify a store",
}
