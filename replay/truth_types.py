"""Definitions of the person message types the distro typestores lack.

ROS 1 bags carry their definitions, but ROS 2 bags written without them (older rosbag2 sqlite3)
would leave these topics unreadable; the readers fall back on these texts (as published by the
packages: leg_tracker, people_msgs, spencer_tracking_msgs) for types the recording does not
define. The field layout must match the publisher's exactly, or the messages do not decode.
"""

from __future__ import annotations

DEFINITIONS: dict[str, str] = {
    "leg_tracker/msg/Person": "geometry_msgs/Pose pose\nuint32 id\n",
    "leg_tracker/msg/PersonArray": "std_msgs/Header header\nleg_tracker/Person[] people\n",
    "leg_tracker/msg/Leg": "geometry_msgs/Point position\nfloat32 confidence\n",
    "leg_tracker/msg/LegArray": "std_msgs/Header header\nleg_tracker/Leg[] legs\n",
    "people_msgs/msg/Person": ("string name\ngeometry_msgs/Point position\n"
                               "geometry_msgs/Point velocity\nfloat64 reliability\n"
                               "string[] tagnames\nstring[] tags\n"),
    "people_msgs/msg/People": "std_msgs/Header header\npeople_msgs/Person[] people\n",
    "people_msgs/msg/PositionMeasurement": (
        "std_msgs/Header header\nstring name\nstring object_id\ngeometry_msgs/Point pos\n"
        "float64 reliability\nfloat64[9] covariance\nbyte initialization\n"),
    "people_msgs/msg/PositionMeasurementArray": (
        "std_msgs/Header header\npeople_msgs/PositionMeasurement[] people\n"
        "float32[] cooccurrence\n"),
    "spencer_tracking_msgs/msg/TrackedPerson": (
        "uint64 track_id\nbool is_occluded\nbool is_matched\nuint64 detection_id\n"
        "duration age\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n"),
    "spencer_tracking_msgs/msg/TrackedPersons": (
        "std_msgs/Header header\nspencer_tracking_msgs/TrackedPerson[] tracks\n"),
}
