"""Files: atomic output directories, lossless multi-layer EXR, the PNG preview, digests, JSON.

The contract of every file hybridocc writes is docs/output_format.md.  Every problem with the
caller's input raises ParameterError; every missing, unwritable, corrupt or truncated file
raises InputFileError naming the path.
"""
from .atomic import OutputStaging, atomic_output_dir, check_output_dir, remove_stale_temporaries, write_outputs
from .digest import buffer_digest, describe_buffer, file_digest, read_json, write_json
from .files import check_input_file
from .exr import (CHANNEL_SUFFIXES, LAYERS_ATTRIBUTE, LOSSLESS_COMPRESSIONS, read_exr, read_exr_channels,
                  read_exr_metadata, write_exr, write_exr_channels)
from .image import (DEFAULT_EXPOSURE_EV, MIDDLE_GREY, WHITE_POINT, auto_exposure, encode_srgb8, exposure_scale,
                    preview_description, preview_srgb, srgb_oetf, tonemap_srgb, write_png)

__all__ = [
    "OutputStaging", "atomic_output_dir", "check_output_dir", "remove_stale_temporaries", "write_outputs", "buffer_digest", "describe_buffer", "file_digest",
    "read_json", "write_json", "check_input_file", "CHANNEL_SUFFIXES", "LAYERS_ATTRIBUTE", "LOSSLESS_COMPRESSIONS", "read_exr",
    "read_exr_channels", "read_exr_metadata", "write_exr", "write_exr_channels", "MIDDLE_GREY", "WHITE_POINT",
    "auto_exposure", "encode_srgb8", "srgb_oetf", "tonemap_srgb", "write_png", "DEFAULT_EXPOSURE_EV",
    "exposure_scale", "preview_description", "preview_srgb",
]
