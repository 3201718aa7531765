"""Fixtures shared by the FMU test modules: one KimaTire.fmu build per test session."""

import pytest


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    """``KimaTire.fmu`` as ``python build_fmu.py`` builds it (native binary where it can be built)."""
    from solver.fmu import build as fmu_build

    return fmu_build.build(tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def unzipped(fmu, tmp_path_factory):
    """That FMU extracted once (fmpy.extract)."""
    fmpy = pytest.importorskip("fmpy")
    return fmpy.extract(str(fmu), unzipdir=str(tmp_path_factory.mktemp("unzipped")))
