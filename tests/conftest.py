import sys
from pathlib import Path

# tests/reference.py: the independent scipy integrator
sys.path.insert(0, str(Path(__file__).parent))

import os

# render_mode="human" runs under pygame's dummy video driver: no screen on CI
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
