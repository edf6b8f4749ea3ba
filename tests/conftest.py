"""Shared fixtures of the fmpy-driven tests: the FMUs written by `make fmus` (or, with
FMU_DIR=<folder> in the environment, the FMUs in that folder)."""
import os
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
FMU_DIR = pathlib.Path(os.environ.get("FMU_DIR", ROOT / "target" / "fmu"))
SHARED = ROOT.parent / "shared"


def fmu_path(model_identifier: str) -> pathlib.Path:
    path = FMU_DIR / f"{model_identifier}.fmu"
    if not path.exists():
        pytest.fail(f"{path} is missing: run `make fmus` first")
    return path


def all_fmus():
    return sorted(FMU_DIR.glob("*.fmu"))


@pytest.fixture
def activation_fmu():
    return fmu_path("Activation")
