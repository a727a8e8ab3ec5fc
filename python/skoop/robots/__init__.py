"""Robots the tasks can use, each declared by a :class:`RobotSpec`."""

from skoop.robots.cyberdog2 import CYBERDOG2
from skoop.robots.spec import RobotSpec

ROBOTS: dict[str, RobotSpec] = {CYBERDOG2.name: CYBERDOG2}


def get_robot(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise KeyError(f"unknown robot {name!r}; known robots: {sorted(ROBOTS)}")
    return ROBOTS[name]


__all__ = ["CYBERDOG2", "ROBOTS", "RobotSpec", "get_robot"]
