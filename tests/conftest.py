"""Shared fixtures: the two robots' models and cells are loaded once per session; an HMI
on a session at full speed, for the wire-level tests."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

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


@pytest.fixture
def hmi() -> Iterator[Any]:
    """An HMI on a fresh session (seed 5, unpaced) served on a free port, its presentation
    loop running; stopped afterwards. (viser and the HMI are imported here only.)"""
    import viser

    from engine.session import Session
    from hmi.app import Hmi

    session = Session(seed=5, realtime=False)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    app = Hmi(server, session)
    stop = threading.Event()
    loop = threading.Thread(target=app.run, args=(stop,), daemon=True)
    loop.start()
    yield app
    stop.set()
    loop.join(timeout=5)
    session.close()
    server.stop()
