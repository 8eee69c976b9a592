"""Recordings in: ``sources`` (:func:`open_recording`, one opener for every kind) →
``frames`` (the lazy :class:`FrameSource`), ``datasets`` (several paths, globs, dataset
roots), ``authors`` (the original authors' folders),
``video`` (video files, TUM RGB-D), ``rosbag`` (ROS 2 bags), ``recording`` (this project's
recordings of demonstrations); ``intrinsics`` and ``poses`` (camera intrinsics, held
positions from pose streams), ``observation`` (RGB-D inputs of the command line),
``arrays`` (array files read safely, time-stamp pairing), ``tables`` (strict CSV/JSON) and
``rerun_file`` (Rerun recordings read back).
"""

from typing import TYPE_CHECKING

from jaxrisk._exports import lazy_exports

if TYPE_CHECKING:  # what type checkers and IDEs see; at run time names load on first use
    from jaxrisk.readers.datasets import expand_inputs as expand_inputs
    from jaxrisk.readers.datasets import find_recordings as find_recordings
    from jaxrisk.readers.frames import Frame as Frame
    from jaxrisk.readers.frames import FrameSource as FrameSource
    from jaxrisk.readers.intrinsics import read_intrinsics as read_intrinsics
    from jaxrisk.readers.poses import camera_poses as camera_poses
    from jaxrisk.readers.recording import Recording as Recording
    from jaxrisk.readers.recording import read_recording as read_recording
    from jaxrisk.readers.rerun_file import read_rrd as read_rrd
    from jaxrisk.readers.sources import open_recording as open_recording

_API = {
    "jaxrisk.readers.sources": ("open_recording",),
    "jaxrisk.readers.frames": ("Frame", "FrameSource"),
    "jaxrisk.readers.datasets": ("expand_inputs", "find_recordings"),
    "jaxrisk.readers.recording": ("Recording", "read_recording"),
    "jaxrisk.readers.intrinsics": ("read_intrinsics",),
    "jaxrisk.readers.poses": ("camera_poses",),
    "jaxrisk.readers.rerun_file": ("read_rrd",),
}
__getattr__, __dir__, __all__ = lazy_exports(__name__, _API)
