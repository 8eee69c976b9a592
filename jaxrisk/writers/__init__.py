"""Outputs: ``atomic`` (the one atomic writer; every file goes through it, output sets are
swapped in whole), ``names`` (portable, unique file-name parts), ``results`` (values CSV,
ranking JSON, images NPZ), ``recording_outputs`` (a scored recording's output set),
``media`` and ``pictures`` (PNG images with colour bars and legends, plots), ``ply`` and
``maps`` (point clouds, risk maps and α-buffer meshes), ``plans``, ``corridors`` and
``corridor_picture`` (plans as files), ``plan_set`` (a plan's output set, written whole),
``costmaps`` (costmaps as robots consume them), ``recording`` (recordings of
demonstrations in the project's format), ``rerun_log`` (a run as a Rerun recording),
``html`` (self-contained HTML pages), ``text`` (user strings shown with control
characters spelled out), ``progress`` (bars on stderr and progress records of long work).
"""
