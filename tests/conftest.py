"""Shared fixtures: robots are loaded once per session (loading is read-only)."""

from __future__ import annotations

import numpy as np
import pytest

from rptc_pin.model.robot import load_robot


@pytest.fixture(scope="session")
def paper_robot():
    return load_robot("paper_2dof")


@pytest.fixture(scope="session")
def panda_robot():
    return load_robot("panda")


@pytest.fixture(scope="session")
def ur5_robot():
    return load_robot("ur5")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
