"""The compiled code's cache is named after the sources it was compiled from
(clutch_rig.physics.jit.COMPILED_SOURCES, source_digest).

numba checks a cached function against its own source file only, yet compiled code keeps the
values of other modules' globals it read when it was compiled (ksnap reads the kernel's layout
slots). Found on 18 Dec 2026: after a kernel change that added a ctl slot, a cached
``ksnap.fill`` read the modes from the old offsets and the snapshot raised ``KeyError: 3``.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

from clutch_rig.physics import jit

PKG = Path(jit.__file__).resolve().parent.parent


def _package_imports(path: Path) -> set[str]:
    """The package's modules (paths under PKG) that ``path`` imports."""
    here = path.relative_to(PKG).parent
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level > 0:
            base = here
            for _ in range(node.level - 1):
                base = base.parent
            mod = base.joinpath(*node.module.split(".")) if node.module else base
            names = [mod / a.name for a in node.names] + [mod]
            for cand in names:
                if (PKG / cand).with_suffix(".py").is_file():
                    out.add(str(cand.with_suffix(".py")))
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clutch_rig"):
            mod = Path(*node.module.split(".")[1:])
            for cand in [mod / a.name for a in node.names] + [mod]:
                if (PKG / cand).with_suffix(".py").is_file():
                    out.add(str(cand.with_suffix(".py")))
    return out


def _defines_compiled(path: Path) -> bool:
    """Whether ``path`` imports the decorator ``jit`` of clutch_rig.physics.jit."""
    return any(isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[-1] == "jit"
               and any(a.name == "jit" for a in node.names)
               for node in ast.walk(ast.parse(path.read_text())))


def test_the_list_holds_every_compiled_module_and_what_it_imports():
    compiled = {str(p.relative_to(PKG)) for p in PKG.rglob("*.py") if _defines_compiled(p)}
    compiled.add("physics/jit.py")
    assert "physics/kernel.py" in compiled and "rig/frame.py" in compiled
    want = set(compiled)
    for rel in compiled:
        want |= _package_imports(PKG / rel)
    assert set(jit.COMPILED_SOURCES) == want


def test_a_change_to_any_listed_source_names_another_directory(tmp_path):
    root = tmp_path / "clutch_rig"
    for rel in jit.COMPILED_SOURCES:
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(PKG / rel, root / rel)
    first = jit.source_digest(root)
    assert first == jit.source_digest(PKG)  # the contents name it, not where they lie
    seen = {first}
    for rel in jit.COMPILED_SOURCES:
        text = (root / rel).read_bytes()
        (root / rel).write_bytes(text + b"\n# one more line\n")
        seen.add(jit.source_digest(root))
        (root / rel).write_bytes(text)
    assert len(seen) == len(jit.COMPILED_SOURCES) + 1
    assert jit.source_digest(root) == first
    (root / "physics" / "ksnap.py").unlink()
    assert jit.source_digest(root) not in seen


def _child_cache(env: dict[str, str], pythonpath: Path) -> str:
    """CACHE_DIR of a child process that imports clutch_rig.physics.jit (nothing compiled)."""
    env = {**env, "PYTHONPATH": str(pythonpath)}
    out = subprocess.run([sys.executable, "-c",
                          "from clutch_rig.physics import jit; print(jit.CACHE_DIR)"],
                         env=env, check=True, capture_output=True, text=True, timeout=120)
    return out.stdout.strip().splitlines()[-1]


def test_a_child_names_the_cache_after_its_own_sources(tmp_path):
    # a parent's choice is inherited through the environment (numba re-reads it): a child that
    # runs another copy of the package (pytest imports the source tree, the nodes it starts the
    # installed copy) must not take the parent's directory. Found in review on 18 Dec 2026: the
    # child used the parent's src-<digest>.
    site = tmp_path / "site"
    shutil.copytree(PKG, site / "clutch_rig", ignore=shutil.ignore_patterns("__pycache__"))
    kernel = site / "clutch_rig" / "physics" / "kernel.py"
    kernel.write_text(kernel.read_text() + "\n# another version\n")
    mine = jit.source_digest(site / "clutch_rig")
    assert mine != jit.source_digest(PKG)
    base = tmp_path / "cache"
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", jit.CHOSEN_ENV)}
    env["XDG_CACHE_HOME"] = str(base)
    parents = str(base / "clutch_rig" / "numba" / ("src-" + jit.source_digest(PKG)))
    inherited = {**env, "NUMBA_CACHE_DIR": parents, jit.CHOSEN_ENV: parents}
    want = str(base / "clutch_rig" / "numba" / ("src-" + mine))
    assert _child_cache(inherited, site) == want
    assert _child_cache(env, site) == want  # nothing inherited: the same
    # a directory the user gave is used as given
    given = str(tmp_path / "mine")
    assert _child_cache({**env, "NUMBA_CACHE_DIR": given}, site) == given
    assert _child_cache({**env, "NUMBA_CACHE_DIR": given, jit.CHOSEN_ENV: parents},
                        site) == given
