"""Nominal controllers, the references they track, and the baseline singularity treatments."""

from mjcbf.control.controllers import TaskSpaceController
from mjcbf.control.references import PathReference, Reference, Waypoint, WaypointReference

__all__ = ["PathReference", "Reference", "TaskSpaceController", "Waypoint", "WaypointReference"]
