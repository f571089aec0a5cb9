"""``python -m hybridocc.cli``: the command line as a module (the ``hybridocc`` script)."""
import sys

from . import console

sys.exit(console())
