"""The outlines of a bead's steady frames, for the contour fit (``sdt-analyze --method contour``).

The frame stage keeps one row per frame, not its edge points; the contour fit reads the steady,
usable frames of each speed to fit again and finds their edges exactly as their measurement did
(:func:`sdt_pipeline.measure.frame_edges` with :func:`~sdt_pipeline.measure.frame_wall_options`:
the points the frame's d came from). At most :data:`MAX_FRAMES_PER_SPEED` frames per speed,
spread over the recording. The points are written to ``contour_edges.npz`` in the bead's
output folder (:data:`EDGES_FILE`: ``points_px_rc`` of all frames, ``frame_start`` where each
frame's points begin, ``recording``, ``frame``, ``omega_rad_s``, ``edge_offset_px``: the
recording's calibrated edge offset and its error), so that a fit can be redone or checked
without the recordings.

G0(t): a bead fitted at one speed gets :data:`WINDOWS_FILE` (:func:`write_time_windows`). A gel
that sets while it spins never reaches a steady shape, so its one speed is flagged
``not_steady`` (a run's segment: never settled); with the contour method that speed is fitted
all the same (:func:`time_varying_speed`): its G0 and Γ are the recording's mean, said in a
warning, and G0(t), Γ(t) per window are the result.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from sdt_pipeline import flags
from sdt_pipeline.findings import Finding
from sdt_pipeline.fit.contour import SpeedOutlines
from sdt_pipeline.fit.contour_laws import source_of
from sdt_pipeline.fit.contour_method import ContourData
from sdt_pipeline.fit.contour_windows import WINDOW_FRAMES, fit_windows, with_window_spread
from sdt_pipeline.image.edge_offset import ProfileSamples, edge_offset, side_samples
from sdt_pipeline.io import atomic_write_bytes
from sdt_pipeline.measure import aggregate_recordings, frame_edges, frame_wall_options
from sdt_pipeline.measure.frame import MIN_EDGE_POINTS
from sdt_pipeline.pipeline.status import LEFT_OUT, Issue
from sdt_pipeline.recordings import iter_frames

__all__ = [
    "EDGES_FILE",
    "MAX_FRAMES_PER_SPEED",
    "MAX_WINDOW_FRAMES",
    "WINDOWS_FILE",
    "bead_outlines",
    "read_outlines",
    "read_windows",
    "time_varying_speed",
    "with_windows",
    "write_time_windows",
]

#: Frames per speed the contour fit reads again (spread evenly over the steady ones), and
#: of them the first whose side profiles calibrate the edge model's offset on the
#: recording's optics (:mod:`sdt_pipeline.image.edge_offset`: about 1-2 s CPU per speed).
MAX_FRAMES_PER_SPEED, CALIBRATION_FRAMES = 20, 4
#: The file of the outlines in a bead's output folder.
EDGES_FILE = "contour_edges.npz"
#: G0(t) of a one-speed bead (:func:`write_time_windows`) and the most frames it reads.
WINDOWS_FILE, MAX_WINDOW_FRAMES = "contour_windows.csv", 400


def _fit_frames(
    rows: pd.DataFrame, limit: int = MAX_FRAMES_PER_SPEED, *, steady: bool = True
) -> pd.DataFrame:
    """The (steady,) usable frames with enough edge points, at most ``limit``."""
    good = rows["usable"].astype(bool)
    if steady:
        good &= rows["steady"].astype(bool)
    good &= rows["n_edge_points"].fillna(0) >= MIN_EDGE_POINTS
    if "outlier" in rows.columns:
        good &= ~rows["outlier"].astype(bool)
    rows = rows[good]
    if len(rows) > limit:
        pick = np.unique(np.linspace(0, len(rows) - 1, limit).round().astype(int))
        rows = rows.iloc[pick]
    return rows


def _read_frames(path: Path, wanted: set[int]) -> dict[int, np.ndarray]:
    """The frames ``wanted`` of a recording, in one pass (a video is decoded once, in order:
    seeking each frame would decode it from the start again)."""
    images: dict[int, np.ndarray] = {}
    if not wanted:
        return images
    last = max(wanted)
    reader = iter_frames(path, native=True)
    try:
        for slot in reader:
            if slot.index in wanted and slot.image is not None:
                images[slot.index] = slot.image
            if slot.index >= last:
                break
    finally:
        reader.close()
    return images


def _outlines(
    bead, recording, rows: pd.DataFrame, m, calibrated: tuple[float, float] | None = None
) -> tuple[SpeedOutlines, list[int]]:
    """The outlines of the frames ``rows`` of one recording, and their frame indices; the edge
    offset ``calibrated`` on the recording (else calibrated here on its first frames)."""
    experiment = bead.experiment
    images = _read_frames(Path(recording.path), set(rows["frame"].astype(int)))
    points, poses, used, sides = [], [], [], []
    for _, row in rows.iterrows():
        image = images.get(int(row["frame"]))
        if image is None:
            continue
        fit = frame_edges(
            image,
            optics=experiment.optics,
            capillary_diameter_mm=experiment.sample.capillary_diameter_mm,
            fit=True,
            **frame_wall_options(row),
        )
        points.append(np.empty((0, 2)) if fit is None else fit.boundary_px_rc)
        poses.append(
            (
                float(row["centroid_row_px"]),
                float(row["centroid_col_px"]),
                math.radians(float(row["axis_angle_deg"])),
            )
        )
        if fit is not None and calibrated is None and len(sides) < CALIBRATION_FRAMES:
            sides.append(side_samples(image, fit, poses[-1][2]))
        used.append(int(row["frame"]))
    cal = calibrated or _calibrated(edge_offset(ProfileSamples.combined(sides)))
    speed = SpeedOutlines(
        label=recording.name,
        omega_rad_s=float(m["omega_rad_s"]),
        points_px_rc=tuple(points),
        poses=np.asarray(poses, dtype=float).reshape(-1, 3),
        aspect_ratio=float(m["aspect_ratio"]),
        edge_offset_px=cal[0],
        edge_offset_err_px=cal[1],
    )
    return speed, used


def _calibrated(found) -> tuple[float, float]:
    """An :class:`~sdt_pipeline.image.edge_offset.EdgeOffset`'s offset and error (nan: none)."""
    return (math.nan, math.nan) if found is None else (found.offset_px, found.err_px)


def time_varying_speed(
    bead, frames: pd.DataFrame, measurements: pd.DataFrame, to_fit: pd.DataFrame,
    issues: list[Issue], method: str,
) -> tuple[pd.DataFrame, list[Issue], pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """``(to_fit, issues, frames, measurements)``: as given, but for the contour method a bead
    of one speed whose shape kept changing (a gel whose modulus changes: fitted per time
    window) is kept, its "left out" issue replaced by a warning that its G0 and Γ are the
    recording's mean: a recording left out only as ``not_steady``, or a run's one segment that
    never settled (its every usable frame then taken as at its speed, its row aggregated again
    from them)."""
    same = (to_fit, issues, frames, measurements)
    if method != "contour" or len(to_fit) or len(measurements) != 1:
        return same
    unsettled = not np.isfinite(measurements.iloc[0]["aspect_ratio"])
    if unsettled:
        frames, measurements = _unsettled_segment(bead, frames, measurements)
    row = measurements.iloc[0]
    allowed = (["not_steady"], []) if unsettled else (["not_steady"],)
    if flags.excluded(row["flags"]) not in allowed or not np.isfinite(row["aspect_ratio"]):
        return same
    text = (  # the windows' file is said where it is written (with_windows)
        f"{row['rpm']:g} rpm ({row['recording']}): the shape kept changing (not steady): the "
        "contour fit of the whole recording gives its mean G0 and Γ; G0(t) and Γ(t) are "
        "fitted per time window"
    )
    short = f"{row['rpm']:g} rpm not steady: fitted per window"
    kept = [i for i in issues if i.kind != LEFT_OUT]
    warning = Issue(text, "warning", short, "speed")
    return measurements.reset_index(drop=True), [*kept, warning], frames, measurements


def _unsettled_segment(
    bead, frames: pd.DataFrame, measurements: pd.DataFrame
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A run's one segment that never settled: its usable frames marked steady and its row
    aggregated again (unchanged when it is no run's or has fewer than two windows' frames)."""
    mine = frames["recording"].astype(str) == str(measurements.iloc[0]["recording"])
    usable = mine & frames["usable"].astype(bool)
    if "segment" not in frames.columns or usable.sum() < 2 * WINDOW_FRAMES:
        return frames, measurements
    frames = frames.assign(steady=frames["steady"].astype(bool) | usable)
    return frames, aggregate_recordings(frames, experiment=bead.experiment)


def read_windows(out_dir: Path) -> pd.DataFrame | None:
    """A bead's :data:`WINDOWS_FILE` (None when it has none)."""
    path = Path(out_dir) / WINDOWS_FILE
    return pd.read_csv(path) if path.is_file() else None


def with_windows(bead, frames: pd.DataFrame, to_fit: pd.DataFrame, result):
    """``result`` after :func:`write_time_windows`: when it wrote the windows, with the
    finding that says so and, where they show a trend, their spread in its errors
    (:func:`~sdt_pipeline.fit.contour_windows.with_window_spread`)."""
    if write_time_windows(bead, frames, to_fit, result) is None:
        return result
    text = f"G0(t) and Γ(t) per time window are in {WINDOWS_FILE} and the report"
    found = Finding("contour_windows", "info", text, (), f"G0(t) per window: {WINDOWS_FILE}")
    result = replace(result, findings=(*result.findings, found))
    return with_window_spread(result, read_windows(bead.out_dir))


def write_time_windows(bead, frames: pd.DataFrame, to_fit: pd.DataFrame, result) -> Path | None:
    """G0(t), Gamma(t) of a bead fitted at one speed: the contour fit per window of its usable
    frames (steady or not: a setting gel's shape keeps changing) with the law of ``result``
    (the bead's contour fit) and its edge offsets (:func:`_window_offsets`), written to
    :data:`WINDOWS_FILE`; None (nothing written, an earlier run's file removed)
    for several speeds or too few frames."""
    path = bead.out_dir / WINDOWS_FILE
    rows = pd.DataFrame()
    if len(to_fit) == 1:
        m = to_fit.iloc[0]
        name = str(m["recording"])
        rows = _fit_frames(
            frames[frames["recording"].astype(str) == name], MAX_WINDOW_FRAMES, steady=False
        )
    if len(rows) < 2 * WINDOW_FRAMES:
        path.unlink(missing_ok=True)
        return None
    recording = {r.name: r for r in bead.recordings}[name]
    entry = (result.contour or {}).get("edge_offsets", {})
    cal = (entry.get("calibrated_px", math.nan), entry.get("calibrated_err_px", math.nan))
    speed, used = _outlines(bead, recording, rows, m, cal if math.isfinite(cal[0]) else None)
    optics = bead.experiment.optics
    parts = (result.contour or {}).get("error_parts", {})
    offsets = _window_offsets((result.contour or {}).get("edge_offsets", {}), m)
    common = [v for k, v in parts.items() if k not in ("edge", "edge_shape")]  # all windows'
    table = fit_windows(
        speed,
        used,
        source=source_of(result.law, result.law_params),
        fps=getattr(optics, "fps", None),
        times_s=None if recording.run is None else recording.run.times_s(used),  # a run's clock
        common_rel=(math.hypot(*(v[0] for v in common)), math.hypot(*(v[1] for v in common))),
        pixel_size_um=optics.pixel_size_um,
        refractive_index=optics.refractive_index,
        R0_m=result.R0_m,
        edge_offsets=offsets,
        delta_rho_kg_m3=bead.experiment.sample.rho_fluid_kg_m3
        - bead.experiment.sample.rho_bead_kg_m3,
    )
    atomic_write_bytes(path, table.to_csv(index=False).encode())
    return path


def _window_offsets(entry: dict, m) -> bool | None:
    """The windows' edge offsets: as the bead's fit chose them on all its frames (one camera's
    edge; one fit per window) where that choice was made on one shape: held (False), or freed
    (True) on a steady speed; else (freed over a changing shape, or refused by it) each window
    chooses again (None)."""
    changing = entry.get("refused", False) or "not_steady" in flags.split(m.get("flags", ""))
    return None if changing else bool(entry.get("fitted"))


def bead_outlines(bead, frames: pd.DataFrame, to_fit: pd.DataFrame) -> ContourData:
    """The outlines of the speeds ``to_fit`` (rows of the bead's measurements), written to
    :data:`EDGES_FILE`.

    Raises
    ------
    RecordingError
        A recording cannot be read again (a frame lost on the way is left out).
    """
    experiment = bead.experiment
    optics = experiment.optics
    recordings = {r.name: r for r in bead.recordings}
    speeds = []
    for _, m in to_fit.iterrows():
        name = str(m["recording"])
        rows = _fit_frames(frames[frames["recording"].astype(str) == name])
        speeds.append(_outlines(bead, recordings[name], rows, m)[0])
    _write(bead.out_dir / EDGES_FILE, speeds, rows_of=frames)
    return ContourData(
        speeds=tuple(speeds),
        pixel_size_um=optics.pixel_size_um,
        refractive_index=optics.refractive_index,
        pixel_size_err_um=getattr(optics, "pixel_size_err_um", 0.0),
        refractive_index_err=getattr(optics, "refractive_index_err", 0.0),
        source=str(bead.out_dir / EDGES_FILE),
    )


def _write(path: Path, speeds: list[SpeedOutlines], *, rows_of: pd.DataFrame) -> None:
    import io

    points = [p for s in speeds for p in s.points_px_rc]
    sizes = [len(p) for p in points]
    arrays = {
        "points_px_rc": np.concatenate(points) if points else np.empty((0, 2)),
        "frame_start": np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
        "recording": np.array([s.label for s in speeds for _ in s.points_px_rc], dtype=str),
        "omega_rad_s": np.array([s.omega_rad_s for s in speeds for _ in s.points_px_rc]),
        "poses": np.concatenate([s.poses for s in speeds]) if speeds else np.empty((0, 3)),
        "aspect_ratio": np.array([s.aspect_ratio for s in speeds for _ in s.points_px_rc]),
        "edge_offset_px": np.array(
            [(s.edge_offset_px, s.edge_offset_err_px) for s in speeds for _ in s.points_px_rc]
        ).reshape(-1, 2),
    }
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def read_outlines(path: str | Path) -> tuple[SpeedOutlines, ...]:
    """The outlines :func:`bead_outlines` wrote (``contour_edges.npz``), per speed."""
    with np.load(path, allow_pickle=False) as npz:
        pts, start = npz["points_px_rc"], npz["frame_start"]
        rec, omega, poses, d = (
            npz["recording"],
            npz["omega_rad_s"],
            npz["poses"],
            npz["aspect_ratio"],
        )
        cal = npz["edge_offset_px"] if "edge_offset_px" in npz else np.full((len(rec), 2), np.nan)
    speeds = []
    for name in dict.fromkeys(rec.tolist()):
        idx = np.flatnonzero(rec == name)
        speeds.append(
            SpeedOutlines(
                label=str(name),
                omega_rad_s=float(omega[idx[0]]),
                points_px_rc=tuple(pts[start[i] : start[i + 1]] for i in idx),
                poses=poses[idx],
                aspect_ratio=float(d[idx[0]]),
                edge_offset_px=float(cal[idx[0], 0]),
                edge_offset_err_px=float(cal[idx[0], 1]),
            )
        )
    return tuple(speeds)
