"""Recordings in: ``sources`` (:func:`open_recording`, one opener for every kind) →
``frames`` (the lazy :class:`FrameSource`), ``datasets`` (several paths, globs, dataset
roots), ``authors`` (the original authors' folders),
``video`` (video files, TUM RGB-D), ``rosbag`` (ROS 2 bags), ``recording`` (this project's
recordings of demonstrations); ``intrinsics`` and ``poses`` (camera intrinsics, held
positions from pose streams), ``observation`` (RGB-D inputs of the command line),
``arrays`` (array files read safely, time-stamp pairing), ``tables`` (strict CSV/JSON) and
``rerun_file`` (Rerun recordings read back).
"""
