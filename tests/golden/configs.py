"""The golden configurations whose digests tests/golden/digests.json holds.

Regenerate (a deliberate act: bump OUTPUT_FORMAT_VERSION in hybridocc/pipeline.py and describe
the change in CHANGELOG.md in the same commit):

    .venv/bin/python tests/golden/configs.py --update
"""
import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
DIGESTS = HERE / "digests.json"

CONFIGS = {
    "default": {
        "description": "the built-in default scene and probe with the default settings (640x480, 128 lights, 512^2)",
        "scene": "default",
        "settings": {},
        "slow": False,
    },
    "courtyard": {
        "description": "a glTF scene graph loaded from data/, 320x240, 64 lights, 256^2 maps, seed 7",
        "scene": "data/courtyard.glb",
        "settings": {"width": 320, "height": 240, "lights": 64, "shadow_resolution": 256, "seed": 7},
        "slow": False,
    },
    "stress": {
        "description": "many lights and a high shadow resolution at a small image: sphere scene, 64x48, "
                       "1024 lights, 1024^2 maps",
        "scene": "sphere",
        "settings": {"width": 64, "height": 48, "lights": 1024, "shadow_resolution": 1024, "ssao_samples": 32},
        "slow": True,
    },
}


def compute(name):
    """Render a golden configuration and return its digest table."""
    import hybridocc as ho
    from hybridocc.oracle.reproducibility import render_digests

    config = CONFIGS[name]
    scene = config["scene"]
    if scene.startswith("data/"):
        scene = str(REPO / scene)
    return render_digests(ho.render(scene, **config["settings"]))


def main():
    parser = argparse.ArgumentParser(description="Compute or regenerate the golden digests.")
    parser.add_argument("--update", action="store_true", help=f"rewrite {DIGESTS.relative_to(REPO)}")
    parser.add_argument("names", nargs="*", default=sorted(CONFIGS))
    args = parser.parse_args()
    from hybridocc.pipeline import OUTPUT_FORMAT_VERSION
    from hybridocc.oracle.reproducibility import digests_json

    table = {"output_format_version": OUTPUT_FORMAT_VERSION,
             "configs": {name: {"description": CONFIGS[name]["description"], "digests": compute(name)}
                         for name in args.names}}
    if args.update:
        DIGESTS.write_text(digests_json(table))
        print(f"wrote {DIGESTS}", file=sys.stderr)
    else:
        sys.stdout.write(json.dumps(table, indent=2, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
