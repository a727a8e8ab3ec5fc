"""Robots the tasks can use, each declared by a :class:`RobotSpec`."""

from skoop.robots.cyberdog2 import CYBERDOG2
from skoop.robots.go2 import GO2
from skoop.robots.spec import RobotSpec, UprightHeights

ROBOTS: dict[str, RobotSpec] = {r.name: r for r in (CYBERDOG2, GO2)}


def get_robot(name: str) -> RobotSpec:
    if name not in ROBOTS:
        raise KeyError(f"unknown robot {name!r}; known robots: {sorted(ROBOTS)}")
    return ROBOTS[name]


__all__ = ["CYBERDOG2", "GO2", "ROBOTS", "RobotSpec", "UprightHeights", "get_robot"]
