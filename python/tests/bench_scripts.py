"""The scripts of bench/ (not a package) imported as modules, for their tests."""

import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def load_bench_script(file_name: str, module_name: str):
    """bench/FILE_NAME as module MODULE_NAME (registered, so its dataclasses find their module)."""
    spec = importlib.util.spec_from_file_location(module_name, ROOT / "bench" / file_name)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module
