import numpy as np
import pytest

from rac.robot import load_robot

PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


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


def rpr_config(rng):
    """A random RPR configuration away from r1 = 0 (the singular set of section 6.1)."""
    return np.array([rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 1.0), rng.uniform(-np.pi, np.pi)])
