"""Shared fixtures. The asset packs must be in the cache (`smpc2rl assets fetch`, which
the README's test command runs first); tests that corrupt a cache work on a copy."""

from __future__ import annotations

import pytest

from tasks import assets


@pytest.fixture(scope="session", autouse=True)
def asset_packs_present() -> None:
    for name in assets.PACKS:
        assets.verify(name)
