"""The stages of the paper's pipeline, each a validating public module over a private Numba kernel
module: rasterize (G-buffer), shadow (per-light orthographic maps), shading (the global pass)
and ssao (the local part)."""
