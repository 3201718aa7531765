"""One-way imports between the stages (docs/architecture.md) and a self-contained repository."""

import ast
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "solver"

#: what each stage may import (besides itself); the picture of docs/architecture.md
ALLOWED = {
    "_version": set(),
    "_jit": set(),
    "errors": set(),
    "contract": set(),
    "_io": {"errors"},
    "seed_data": {"_io", "errors"},
    "model": {"_io", "contract", "errors", "seed_data"},
    "kima": {"_io", "_jit", "contract", "errors", "model", "seed_data"},
    "mf": {"_io", "_jit", "contract", "errors", "kima", "model", "seed_data"},
    "fmu": {"_io", "_version", "contract", "errors", "kima", "mf", "model"},
    "fmu_support": {"contract", "fmu", "mf"},
    "cosim": {"_io", "_jit", "_version", "cli", "contract", "errors", "fmu", "kima", "mf", "model",
              "seed_data"},
    "gap": {"_io", "_jit", "_version", "cli", "contract", "errors", "kima", "mf", "model", "seed_data"},
    "fe": {"_io", "_jit", "_version", "errors", "model"},
    "cli": {"_version", "errors"},
    "solver": {"_version", "errors", "kima", "model"},
}


#: module-level exceptions, each with its reason: the KIMA calibration against the seed's MF fits
#: evaluates them with the one MF implementation (solver.mf.fitting imports no KIMA code)
EXCEPTIONS = {("solver.kima.identify", "solver.mf.fitting")}


def _stage(mod):
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "solver"


def _edges():
    """(importing module, imported module) for every import of the package by itself."""
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(ROOT).with_suffix("")
        mod = ".".join(rel.parts)
        pkg = mod[: -len(".__init__")] if f.name == "__init__.py" else mod.rsplit(".", 1)[0]
        if f.name == "__init__.py":
            mod = pkg
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                if target.split(".")[0] == "solver":
                    targets = [target] if node.module else [f"{target}.{a.name}" for a in node.names]
                    for t in targets:
                        yield mod, t
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.split(".")[0] == "solver":
                        yield mod, a.name


def test_stages_import_only_downwards():
    bad = []
    for mod, target in _edges():
        a, b = _stage(mod), _stage(target)
        if a == b or (mod, target) in EXCEPTIONS:
            continue
        if a not in ALLOWED:
            bad.append(f"{mod}: stage {a!r} is not in the architecture")
        elif b not in ALLOWED[a]:
            bad.append(f"{mod} imports {target} ({a} -> {b})")
    assert not bad, "\n".join(bad)


def _top_level_imports(mod):
    """Modules of the package that ``mod`` imports when it is imported (module body only)."""
    path = PKG.parent / (mod.replace(".", "/") + ".py")
    if not path.is_file():
        path = PKG.parent / mod.replace(".", "/") / "__init__.py"
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    out = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg.split(".")[: len(pkg.split(".")) - (node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
            for cand in [target] + [f"{target}.{a.name}" for a in node.names]:
                p = PKG.parent / cand.replace(".", "/")
                if p.with_suffix(".py").is_file() or (p / "__init__.py").is_file():
                    out.add(cand)
    return out


def test_no_import_cycle_between_kima_and_mf():
    """kima.identify imports mf.fitting: nothing that import loads may import the kima stage."""
    seen, todo = set(), ["solver.mf", "solver.mf.fitting"]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        todo.extend(_top_level_imports(m))
    assert "solver.mf.kernels" in seen                                   # the walk works
    assert not any(_stage(m) == "kima" for m in seen), sorted(seen)


def test_physics_never_imports_fmu_cosim_or_gap():
    for mod, target in _edges():
        if _stage(mod) in ("model", "kima", "mf", "contract", "_jit", "errors", "_io", "seed_data"):
            assert _stage(target) not in ("fmu", "fmu_support", "cosim", "gap"), (mod, target)


def _tracked_text_files():
    try:
        out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    for name in out.splitlines():
        p = ROOT / name
        if p.is_file() and p.suffix in (".py", ".md", ".toml", ".csv", ".json", ".txt", ".cfg", ""):
            yield name, p.read_text(encoding="utf-8", errors="replace")


def test_repository_cites_only_its_own_docs():
    """No citation of documents outside the repository, no machine paths."""
    design = "DESIGN" + ".md"          # split so that this file does not cite it either
    for name, text in _tracked_text_files():
        assert design not in text, name
        for bad in ("/" + "work/", "../" + "shared", "/" + "home/"):
            assert bad not in text, (name, bad)


def test_design_doc_exists_and_is_cited():
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    for sec in ("§1 Units", "§2 Frames and signs", "§4 The tire's inputs", "§5 The FMU", "§8 Data files"):
        assert sec in text
    assert not (ROOT / "docs" / "helpers").exists()
