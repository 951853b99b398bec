"""Shared fixtures: one env per test module (compiling the scene takes ~50 ms)."""

from __future__ import annotations

import warnings

import pytest

from peg_env.env import PegInHoleEnv


@pytest.fixture(scope="module")
def env() -> PegInHoleEnv:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a MuJoCo or Gymnasium warning at build time is a bug
        environment = PegInHoleEnv(mode="hover")  # probe physics; the DMP approach is tested apart
    yield environment
    environment.close()
