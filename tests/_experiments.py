"""The scripts of ``experiments/`` as modules, for the tests that drive them (shared by several test folders)."""

from __future__ import annotations

import importlib.util
import os
import sys

EXPERIMENTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "experiments")


def load_script(name: str):
    """``experiments/NAME.py`` imported as the module ``NAME`` (registered in ``sys.modules``: dataclasses look it up)."""
    spec = importlib.util.spec_from_file_location(name, os.path.join(EXPERIMENTS, f"{name}.py"))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod
