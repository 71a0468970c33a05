"""Shared fixtures: the two robots' models and cells are loaded once per session."""

from __future__ import annotations

import pytest

from engine.cell.description import CellSpec, load_cell
from engine.robot.model import ArmModel


@pytest.fixture(scope="session")
def lrmate_spec() -> CellSpec:
    return load_cell("lrmate200ic")


@pytest.fixture(scope="session")
def m20ia_spec() -> CellSpec:
    return load_cell("m20ia")


@pytest.fixture(scope="session")
def lrmate(lrmate_spec: CellSpec) -> ArmModel:
    return ArmModel(lrmate_spec.urdf)


@pytest.fixture(scope="session")
def m20ia(m20ia_spec: CellSpec) -> ArmModel:
    return ArmModel(m20ia_spec.urdf)
