"""Fixtures for the control tests."""

from __future__ import annotations

import pytest

import safetouch


@pytest.fixture
def cora() -> safetouch.Robot:
    return safetouch.load_robot("cora")
