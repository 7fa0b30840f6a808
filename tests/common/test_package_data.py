"""A regular (not editable) `pip install .` carries every file the code opens beside its
modules: pyproject's package-data names each non-Python file under services/ (the Lola and
planner grammars were missing: every spec failed with FileNotFoundError on grammar.lark)."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = (".md",)  # read by people, not opened by the code


def test_every_data_file_under_services_is_package_data():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    data = conf["tool"]["setuptools"]["package-data"]
    missing = []
    for f in sorted((ROOT / "services").rglob("*")):
        if (not f.is_file() or f.suffix in (".py", ".pyc", *DOCS)
                or "__pycache__" in f.parts):
            continue
        rel = f.relative_to(ROOT)
        owners = [(pkg, pats) for pkg, pats in data.items()
                  if rel.parts[:len(pkg.split("."))] == tuple(pkg.split("."))]
        if not any(fnmatch.fnmatch(str(rel.relative_to(*pkg.split("."))), p)
                   for pkg, pats in owners for p in pats):
            missing.append(str(rel))
    assert not missing, f"not in [tool.setuptools.package-data]: {missing}"
    assert (ROOT / "services" / "lola" / "grammar.lark").is_file()  # the check saw files
