"""The output set of ``jaxrisk score`` on recordings, written as the chunks are scored.

Inside the output directory (built under a temporary name and swapped in whole):

=============================================  ================================================
``values.csv``                                 recording, frame number, time (s), held, risk,
                                               valid
``ranking.json``                               per held object (unique keys), safest first
``values_<held>.png``                          value curves: frame risk per recording
``run.json``                                   sources, conventions, dropped frames, timings
``frames/<rec>/<held>/<frame>_risk.png``       turbo risk with a labelled colour bar
``frames/<rec>/<held>/<frame>_overlay.png``    risk over the RGB frame
``frames/<rec>/<held>/<frame>_reason.png``     hazard reasons with their legend
``frames/<rec>/<frame>_category.png``          scene categories with their legend
``video/<rec>__<held>.mp4``                    the overlay as a video, per recording and held
``ply/<rec>_<frame>.ply``                      the frame's points with RGB and risk per held
=============================================  ================================================
"""

import os

import cv2
import numpy as np

from jaxrisk.writers import pictures
from jaxrisk.writers.media import plot_curves, write_png
from jaxrisk.writers.names import file_name, unique_names
from jaxrisk.writers.ply import write_ply


class RecordingOutputs:
    """Per-chunk pictures, videos and point clouds of scored recordings (module docstring).

    Args:
        out: the (temporary) output directory.
        sources: the recordings being scored.
        held_names: unique held-object names.
        bundle: the model bundle (category names, reasons and their colours).
        pictures: write the per-frame PNGs, every ``every``-th frame.
        video: write one MP4 per recording and held object.
        ply: frame numbers whose point clouds to write.
    """

    def __init__(
        self, out, sources, held_names, bundle, *, pictures=False, every=1, video=False, ply=()
    ):
        # file-name parts unique after sanitising ("cup?" and "cup!" would both be "cup")
        self.out, self.sources = out, sources
        self.held = unique_names([file_name(h) for h in held_names])
        self.held_names = held_names
        self.categories = bundle.categories
        self.reasons = bundle.risk_lut.reasons
        self.colours = bundle.risk_lut.colours()
        self.pictures, self.every, self.video, self.ply = pictures, max(1, every), video, set(ply)
        self.names = unique_names([file_name(s.name) for s in sources])
        self._writers: dict = {}
        self._seen = [0] * len(sources)  # frames of each source handled so far
        self.written_ply: list[str] = []

    @property
    def needs_images(self) -> bool:
        return self.pictures or self.video or bool(self.ply)

    def on_chunk(self, i: int, chunk, result) -> None:
        """Write what this chunk of source ``i`` contributes."""
        if not self.needs_images:
            return
        im = result.images
        risk, valid = np.asarray(im.risk[0]), np.asarray(im.valid[0])
        reason, category = np.asarray(im.reason[0]), np.asarray(im.category[0])
        rec = self.names[i]
        for j, number in enumerate(chunk.numbers):
            number, position = int(number), self._seen[i] + j
            rgb = chunk.rgb[j]
            if self.pictures and position % self.every == 0:
                self._frame_pictures(rec, number, rgb, risk[j], valid[j], reason[j], category[j])
            if self.video:
                for k, held in enumerate(self.held):
                    frame = pictures.overlay_picture(rgb, risk[j, k], valid[j, k])
                    self._video_frame(i, rec, held, frame)
            if number in self.ply:
                self._frame_ply(i, rec, number, rgb, chunk.depth[j], risk[j], valid[j])
        self._seen[i] += len(chunk)

    def _frame_pictures(self, rec, number, rgb, risk, valid, reason, category) -> None:
        base = os.path.join(self.out, "frames", rec)
        for k, held in enumerate(self.held):
            stem = os.path.join(base, held, f"{number:06d}")
            write_png(f"{stem}_risk.png", pictures.risk_picture(risk[k], valid[k]))
            write_png(f"{stem}_overlay.png", pictures.overlay_picture(rgb, risk[k], valid[k]))
            write_png(
                f"{stem}_reason.png",
                pictures.reason_picture(reason[k], valid[k], self.reasons, self.colours),
            )
        any_valid = valid.any(axis=0)
        picture = pictures.category_picture(category, any_valid, self.categories)
        write_png(os.path.join(base, f"{number:06d}_category.png"), picture)

    def _video_frame(self, i, rec, held, frame) -> None:
        key = (rec, held)
        if key not in self._writers:
            path = os.path.join(self.out, "video", f"{rec}__{held}.mp4")
            os.makedirs(os.path.dirname(path), exist_ok=True)
            stamps = self.sources[i].stamps
            steps = np.diff(stamps[np.isfinite(stamps)])
            fps = float(1.0 / np.median(steps)) if len(steps) and np.median(steps) > 0 else 10.0
            size = (frame.shape[1], frame.shape[0])
            writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
            if not writer.isOpened():
                raise OSError(f"cannot write {path} (OpenCV has no mp4v encoder here)")
            self._writers[key] = (writer, path)
        self._writers[key][0].write(np.ascontiguousarray(frame[..., ::-1]))

    def _frame_ply(self, i, rec, number, rgb, depth, risk, valid) -> None:
        from jaxrisk.core.geometry import back_project

        k = self.sources[i].intrinsics
        ok = np.isfinite(depth) & (depth > 0)
        if k is None or not ok.any():
            return
        points = back_project(np.nan_to_num(depth).astype(np.float64), k)[ok]
        colour = rgb if rgb.shape[:2] == depth.shape else cv2.resize(rgb, depth.shape[::-1])
        vertex = {"x": points[:, 0], "y": points[:, 1], "z": points[:, 2]}
        vertex.update(red=colour[ok][:, 0], green=colour[ok][:, 1], blue=colour[ok][:, 2])
        for n in range(risk.shape[0]):
            vertex[f"risk_{n}"] = np.where(valid[n][ok], risk[n][ok], np.nan)
        comments = [f"jaxrisk risk of {rec} frame {number}: camera frame, metres"]
        comments += [f"risk_{n}: held object {name}" for n, name in enumerate(self.held_names)]
        path = os.path.join(self.out, "ply", f"{rec}_{number:06d}.ply")
        write_ply(path, vertex, comments=tuple(comments))
        self.written_ply.append(path)

    def close(self) -> list[str]:
        """Finish the videos; the paths written."""
        paths = []
        for writer, path in self._writers.values():
            writer.release()
            paths.append(path)
        self._writers.clear()
        return paths


def value_plots(out: str, scores, held_names) -> list[str]:
    """``values_<held>.png``: frame risk per recording over frames."""
    paths = []
    for k, held in enumerate(held_names):
        rows = [v[:, k] for v in scores.frame_values]
        valid = [ok[:, k] for ok in scores.frame_valid]
        rows = [np.where(ok, r, np.nan) for r, ok in zip(rows, valid, strict=True)]
        path = os.path.join(out, f"values_{file_name(held)}.png")
        write_png(path, plot_curves(rows, list(scores.names), f"frame risk, held {held}"))
        paths.append(path)
    return paths
