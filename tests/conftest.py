"""Shared fixtures (the simulated sessions themselves are cached in ``simcache``)."""

import pytest

from simcache import simulated_copy


@pytest.fixture(scope="session")
def chamber_sim():
    """A factory: ``chamber_sim(k)`` -> a fresh copy of the chamber with the target at ``k``."""

    def make(k: int | None = None):
        return simulated_copy("chamber" if k is None else f"chamber:{k}")

    return make
