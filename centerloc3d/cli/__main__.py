"""``python -m centerloc3d.cli`` (e.g. under torchrun)."""
import sys

from . import main

sys.exit(main())
