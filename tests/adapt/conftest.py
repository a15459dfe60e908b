import pytest

from tests.training.conftest import TINY


@pytest.fixture
def tiny():
    return dict(TINY)
