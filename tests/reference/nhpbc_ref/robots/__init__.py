"""Robots from URDF (Pinocchio, yourdfpy, example-robot-data)."""

from .loading import (
    EXAMPLE_ROBOTS,
    RobotDescription,
    available_example_robots,
    example_robot_data_share,
    example_robot_path,
    load_robot,
    place_in_world,
    world_placement,
)

__all__ = [
    "EXAMPLE_ROBOTS",
    "RobotDescription",
    "available_example_robots",
    "example_robot_data_share",
    "example_robot_path",
    "load_robot",
    "place_in_world",
    "world_placement",
]
