import numpy as np
import pytest
from helpers import PANDA_FINGERS

from rac.robot import load_robot


@pytest.fixture(scope="session")
def rpr():
    return load_robot("rpr")


@pytest.fixture(scope="session")
def panda():
    return load_robot("panda", locked_joints=PANDA_FINGERS)


@pytest.fixture(scope="session")
def kinova():
    return load_robot("kinova")  # three continuous joints, loaded as angles


@pytest.fixture(scope="session")
def ur5():
    return load_robot("ur5")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
