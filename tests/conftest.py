"""Test-wide setup: the repository root on sys.path (for `mdecli`), and the src packages for
plain-Python tests that run without a built workspace."""
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
for p in [ROOT, *(ROOT / 'src').iterdir()]:
    if p.is_dir() and str(p) not in sys.path:
        sys.path.insert(0, str(p))
