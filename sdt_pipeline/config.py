"""Settings of an experiment, read from ``experiment.toml`` into frozen dataclasses.

A bead folder may hold its own ``experiment.toml``; the ``video_dir/`` above it may hold one
shared by all beads. Keys of the bead's file override the shared file's, key by key inside each
table; either file alone is enough. Layout (see README)::

    [optics]      pixel_size_um (required), refractive_index (required), axis = "auto",
                  roi_px = [row0, col0, row1, col1] (optional); imaging = "fluorescence"
                  | "brightfield", fps, pixel_size_err_um, refractive_index_err (optional)
    [sample]      kind = "bead" (default) | "drop";
                  a bead: rho_bead_kg_m3, rho_fluid_kg_m3 (required); R0_um, R0_err_um,
                  capillary_diameter_mm, temperature_C (optional);
                  a drop: rho_drop_kg_m3, rho_fluid_kg_m3 (required); rho_err_kg_m3,
                  capillary_diameter_mm, temperature_C (optional)
    [videos]      "file name" = rpm, or "file name" = {rpm = ..., start_s = ...}  (optional)
    [recordings]  exclude = ["name", "pattern*", ...], skip_frames = N or [i, j, ...]
                  (optional)
    [model]       law = "neo-hookean" | "mooney-rivlin" | "gent" | "auto", c2, Jm (optional)

``roi_px`` is the region of interest of every frame: rows ``row0 <= r < row1`` and columns
``col0 <= c < col1`` (0-based pixels, as numpy slices); the rest of the frame is not looked at,
and positions in the results stay in full-frame pixels. ``exclude`` leaves recordings out
without moving files: each entry is a recording's file or folder name, with or without
extension, or a shell pattern (``*``, ``?``, ``[...]``) matched against both. ``skip_frames``
leaves frames of every recording out of the analysis: an integer ``N`` skips the first ``N``
frames, a list the frames of those numbers (0-based, the ``frame`` column of ``frames.csv``).

Liquid drops (``[sample] kind = "drop"``, :class:`DropSample`; docs/drop_analysis.md): in a
shared file the other kind's keys are left to its folders; in a folder's own file, an error.

Every problem is a :class:`~sdt_pipeline.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sdt_pipeline.errors import ConfigError
from solver.laws import LAWS

__all__ = [
    "CONFIG_NAME",
    "IMAGING_CHOICES",
    "SAMPLE_KINDS",
    "DropSample",
    "Experiment",
    "FrameSkip",
    "ModelSettings",
    "Optics",
    "Sample",
    "load_experiment",
]

CONFIG_NAME = "experiment.toml"
AXIS_CHOICES = ("horizontal", "vertical", "auto")

_OPTICS_KEYS = {
    "pixel_size_um",
    "refractive_index",
    "axis",
    "roi_px",
    "imaging",
    "fps",
    "pixel_size_err_um",
    "refractive_index_err",
}
IMAGING_CHOICES = ("fluorescence", "brightfield")
SAMPLE_KINDS = ("bead", "drop")
_DROP_REQUIRED = ("rho_drop_kg_m3", "rho_fluid_kg_m3")
_DROP_OPTIONAL = ("rho_err_kg_m3", "capillary_diameter_mm", "temperature_C")
_VIDEO_KEYS = {"rpm", "start_s"}
_RECORDINGS_KEYS = {"exclude", "skip_frames"}
_SAMPLE_REQUIRED = ("rho_bead_kg_m3", "rho_fluid_kg_m3")
_SAMPLE_OPTIONAL = ("R0_um", "R0_err_um", "capillary_diameter_mm", "temperature_C")
_TABLES = ("optics", "sample", "videos", "recordings", "model")


@dataclass(frozen=True)
class Optics:
    """Imaging settings.

    Attributes
    ----------
    pixel_size_um : float
        Size of a pixel on the object side, along the capillary axis (µm). Pixels are square.
    refractive_index : float
        Refractive index ``n`` of the outer fluid; the capillary magnifies the image across its
        axis by ``n``. ``1.0`` means the images are already corrected.
    axis : str
        Direction of the capillary axis in the image: ``"horizontal"`` (along the columns),
        ``"vertical"`` (along the rows) or ``"auto"`` (found from the images).
    roi_px : tuple[int, int, int, int] or None
        Region of interest ``(row0, col0, row1, col1)``: only rows ``row0 <= r < row1`` and
        columns ``col0 <= c < col1`` of each frame are analysed; None (default): all of it.
    imaging : {"fluorescence", "brightfield"}
        How the sample is seen: fluorescence (bright on dark; beads and drops) or brightfield
        (backlit: a dark silhouette on a bright background; drops only).
    fps : float or None
        Acquisition frame rate (frames per second); None: a video's own rate, none for images.
    pixel_size_err_um, refractive_index_err : float
        1-sigma errors of the pixel size and of ``n`` (drops: systematic errors of Γ).
    """

    pixel_size_um: float
    refractive_index: float
    axis: str = "auto"
    roi_px: tuple[int, int, int, int] | None = None
    imaging: str = "fluorescence"
    fps: float | None = None
    pixel_size_err_um: float = 0.0
    refractive_index_err: float = 0.0


@dataclass(frozen=True)
class Sample:
    """The bead and the outer fluid.

    Attributes
    ----------
    rho_bead_kg_m3, rho_fluid_kg_m3 : float
        Densities of the bead and of the (denser) outer fluid.
    R0_um, R0_err_um : float or None
        Radius of the bead at rest and its uncertainty when measured independently; ``None``
        means it is measured from the bead's volume in the recordings.
    capillary_diameter_mm, temperature_C : float or None
        Informative; the capillary diameter bounds the plausible bead size.
    """

    rho_bead_kg_m3: float
    rho_fluid_kg_m3: float
    R0_um: float | None = None
    R0_err_um: float | None = None
    capillary_diameter_mm: float | None = None
    temperature_C: float | None = None

    @property
    def delta_rho_kg_m3(self) -> float:
        """Density difference ``rho_fluid - rho_bead`` (positive)."""
        return self.rho_fluid_kg_m3 - self.rho_bead_kg_m3

    @property
    def kind(self) -> str:
        """``"bead"``."""
        return "bead"


@dataclass(frozen=True)
class DropSample:
    """A liquid drop and the outer fluid (``[sample] kind = "drop"``).

    Attributes
    ----------
    rho_drop_kg_m3, rho_fluid_kg_m3 : float
        Densities of the drop and of the (denser) outer fluid.
    rho_err_kg_m3 : float
        1-sigma error of each density (independent; ``sqrt(2)`` times it on their difference).
    capillary_diameter_mm, temperature_C : float or None
        Informative; the capillary diameter tells the walls from the drop.
    """

    rho_drop_kg_m3: float
    rho_fluid_kg_m3: float
    rho_err_kg_m3: float = 0.0
    capillary_diameter_mm: float | None = None
    temperature_C: float | None = None

    @property
    def delta_rho_kg_m3(self) -> float:
        """Density difference ``rho_fluid - rho_drop`` (positive)."""
        return self.rho_fluid_kg_m3 - self.rho_drop_kg_m3

    @property
    def delta_rho_err_kg_m3(self) -> float:
        """1-sigma error of the difference (two independent densities)."""
        return math.sqrt(2.0) * self.rho_err_kg_m3

    @property
    def kind(self) -> str:
        """``"drop"``."""
        return "drop"


@dataclass(frozen=True)
class FrameSkip:
    """The frames of every recording left out of the analysis (``[recordings] skip_frames``).

    Attributes
    ----------
    first : int
        The first ``first`` frames are skipped.
    frames : tuple[int, ...]
        These frame numbers (0-based, sorted) are skipped too.
    """

    first: int = 0
    frames: tuple[int, ...] = ()

    def __contains__(self, index: object) -> bool:
        """Whether frame ``index`` is skipped."""
        return isinstance(index, int) and (index < self.first or index in self.frames)

    def __bool__(self) -> bool:
        return self.first > 0 or bool(self.frames)


@dataclass(frozen=True)
class ModelSettings:
    """``[model]``: the strain-energy law (None: the fit's default) and its fixed parameters."""

    law: str | None = None
    law_params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Experiment:
    """Everything ``experiment.toml`` says about one bead.

    Attributes
    ----------
    optics : Optics
    sample : Sample or DropSample
        A bead's or a liquid drop's (``[sample] kind``; :attr:`kind`).
    videos : dict[str, float]
        Recording file (or folder) name -> rpm, from the ``[videos]`` table.
    sources : tuple[Path, ...]
        The ``experiment.toml`` files read, shared one first.
    exclude : tuple[str, ...]
        Recordings left out (``[recordings] exclude``): names or shell patterns.
    skip_frames : FrameSkip
        Frames of every recording left out (``[recordings] skip_frames``).
    start_times_s : dict[str, float]
        Recording name -> time of its first frame (``[videos] "name" = {start_s = ...}``).
    model : ModelSettings
        The bead's strain-energy law and fixed law parameters (``[model]``).
    """

    optics: Optics
    sample: Sample | DropSample
    videos: dict[str, float] = field(default_factory=dict)
    sources: tuple[Path, ...] = ()
    exclude: tuple[str, ...] = ()
    skip_frames: FrameSkip = field(default_factory=FrameSkip)
    start_times_s: dict[str, float] = field(default_factory=dict)
    model: ModelSettings = field(default_factory=ModelSettings)

    @property
    def kind(self) -> str:
        """``"bead"`` or ``"drop"`` (``[sample] kind``)."""
        return self.sample.kind


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror})") from None
    for key, value in data.items():
        if key not in _TABLES:
            raise ConfigError(f"{path}: unknown table or key '{key}' (expected {_TABLES})")
        if not isinstance(value, dict):
            raise ConfigError(f"{path}: '{key}' must be a table ([{key}])")
    return data


def _merge(files: list[tuple[Path, dict[str, Any]]]) -> dict[str, dict[str, tuple[Any, Path]]]:
    """Per table, key -> (value, file it came from); later files override earlier ones."""
    merged: dict[str, dict[str, tuple[Any, Path]]] = {t: {} for t in _TABLES}
    for path, data in files:
        for table, entries in data.items():
            for key, value in entries.items():
                merged[table][key] = (value, path)
    return merged


def _number(entry: tuple[Any, Path], table: str, key: str, *, positive: bool = True) -> float:
    value, path = entry
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: [{table}] {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise ConfigError(f"{path}: [{table}] {key} must be a positive number, got {value!r}")
    return value


def _required(table_entries, table: str, key: str, files: list[Path]) -> tuple[Any, Path]:
    if key not in table_entries:
        where = " or ".join(str(p) for p in files)
        raise ConfigError(f"{where}: missing required key [{table}] {key}")
    return table_entries[key]


def _check_unknown(entries, table: str, allowed: set[str]) -> None:
    for key, (_, path) in entries.items():
        if key not in allowed:
            raise ConfigError(
                f"{path}: unknown key [{table}] {key} (expected one of {sorted(allowed)})"
            )


def _settings_files(
    bead_dir: Path, top_dir: str | Path | None, shared_file: str | Path | None
) -> list[Path]:
    """The settings files to read for ``bead_dir``, the shared one first (see
    :func:`load_experiment`)."""
    own = bead_dir / CONFIG_NAME
    if top_dir is not None and shared_file is not None:
        raise ValueError("load_experiment: give top_dir or shared_file, not both")
    if top_dir is not None and Path(top_dir).resolve() != bead_dir.resolve():
        shared_file = Path(top_dir) / CONFIG_NAME
    elif shared_file is not None:
        shared_file = Path(shared_file)
        if not shared_file.is_file():
            raise ConfigError(f"{shared_file}: shared settings file not found")
    candidates = []
    if shared_file is not None and shared_file.resolve() != own.resolve():
        candidates.append(shared_file)
    candidates.append(own)
    paths = [p for p in candidates if p.is_file()]
    if not paths:
        raise ConfigError(f"{own}: not found (every bead needs its settings)")
    return paths


def _optics(opt: dict[str, tuple[Any, Path]], paths: list[Path]) -> Optics:
    """The ``[optics]`` table, checked."""
    _check_unknown(opt, "optics", _OPTICS_KEYS)
    pixel = _number(_required(opt, "optics", "pixel_size_um", paths), "optics", "pixel_size_um")
    n_entry = _required(opt, "optics", "refractive_index", paths)
    n = _number(n_entry, "optics", "refractive_index")
    if n < 1.0:
        raise ConfigError(f"{n_entry[1]}: [optics] refractive_index must be >= 1, got {n}")
    axis = "auto"
    if "axis" in opt:
        axis, path = opt["axis"]
        if axis not in AXIS_CHOICES:
            raise ConfigError(f"{path}: [optics] axis must be one of {AXIS_CHOICES}, got {axis!r}")
    roi = _roi(opt["roi_px"]) if "roi_px" in opt else None
    imaging = "fluorescence"
    if "imaging" in opt:
        imaging, path = opt["imaging"]
        if imaging not in IMAGING_CHOICES:
            raise ConfigError(
                f"{path}: [optics] imaging must be one of {IMAGING_CHOICES}, got {imaging!r}"
            )
    fps = _number(opt["fps"], "optics", "fps") if "fps" in opt else None
    errors = {
        key: _number(opt[key], "optics", key, positive=False)
        for key in ("pixel_size_err_um", "refractive_index_err")
        if key in opt
    }
    for key, value in errors.items():
        if value < 0:
            raise ConfigError(f"{opt[key][1]}: [optics] {key} must be >= 0, got {value}")
    return Optics(
        pixel_size_um=pixel,
        refractive_index=n,
        axis=axis,
        roi_px=roi,
        imaging=imaging,
        fps=fps,
        **errors,
    )


def _int_list(value: Any) -> list[int] | None:
    """``value`` as a list of non-negative integers, or None when it is not one."""
    if not isinstance(value, list):
        return None
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value):
        return None
    return list(value)


def _roi(entry: tuple[Any, Path]) -> tuple[int, int, int, int]:
    """``[optics] roi_px``: four pixel indices ``[row0, col0, row1, col1]``, a non-empty box."""
    value, path = entry
    box = _int_list(value)
    if box is None or len(box) != 4:
        raise ConfigError(
            f"{path}: [optics] roi_px must be four non-negative integers "
            f"[row0, col0, row1, col1], got {value!r}"
        )
    row0, col0, row1, col1 = box
    if row1 <= row0 or col1 <= col0:
        raise ConfigError(
            f"{path}: [optics] roi_px {box} is empty: it needs row0 < row1 and col0 < col1"
        )
    return row0, col0, row1, col1


def _recordings(rec: dict[str, tuple[Any, Path]]) -> tuple[tuple[str, ...], FrameSkip]:
    """The ``[recordings]`` table: ``exclude`` (names or patterns) and ``skip_frames``."""
    _check_unknown(rec, "recordings", _RECORDINGS_KEYS)
    exclude: tuple[str, ...] = ()
    if "exclude" in rec:
        value, path = rec["exclude"]
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise ConfigError(
                f"{path}: [recordings] exclude must be a list of recording names, got {value!r}"
            )
        exclude = tuple(value)
    skip = FrameSkip()
    if "skip_frames" in rec:
        value, path = rec["skip_frames"]
        frames = _int_list(value)
        if isinstance(value, int) and not isinstance(value, bool) and value >= 0:
            skip = FrameSkip(first=value)
        elif frames is not None:
            skip = FrameSkip(frames=tuple(sorted(set(frames))))
        else:
            raise ConfigError(
                f"{path}: [recordings] skip_frames must be a number of first frames (e.g. 5) or "
                f"a list of frame numbers from 0 (e.g. [0, 1, 7]), got {value!r}"
            )
    return exclude, skip


def _sample(smp: dict[str, tuple[Any, Path]], paths: list[Path]) -> Sample:
    """The ``[sample]`` table of a bead, checked (lighter than the fluid; no error without R0)."""
    _check_unknown(smp, "sample", set(_SAMPLE_REQUIRED) | set(_SAMPLE_OPTIONAL))
    values: dict[str, float | None] = {}
    for key in _SAMPLE_REQUIRED:
        values[key] = _number(_required(smp, "sample", key, paths), "sample", key)
    for key in _SAMPLE_OPTIONAL:
        if key in smp:
            values[key] = _number(smp[key], "sample", key, positive=key != "temperature_C")
    sample = Sample(**values)
    if sample.delta_rho_kg_m3 <= 0:
        path = smp["rho_fluid_kg_m3"][1]
        raise ConfigError(
            f"{path}: [sample] rho_fluid_kg_m3 ({sample.rho_fluid_kg_m3}) must exceed "
            f"rho_bead_kg_m3 ({sample.rho_bead_kg_m3}); a denser bead is not held on the axis"
        )
    if sample.R0_err_um is not None and sample.R0_um is None:
        path = smp["R0_err_um"][1]
        raise ConfigError(f"{path}: [sample] R0_err_um given without R0_um")
    return sample


# --- liquid drops ([sample] kind = "drop", [videos] start times) ------------------------------


def _kind(smp: dict[str, tuple[Any, Path]]) -> str:
    """``[sample] kind``, checked (default ``"bead"``)."""
    if "kind" not in smp:
        return "bead"
    kind, path = smp["kind"]
    if kind not in SAMPLE_KINDS:
        raise ConfigError(f"{path}: [sample] kind must be one of {SAMPLE_KINDS}, got {kind!r}")
    return kind


def _own_keys(smp: dict[str, tuple[Any, Path]], kind: str, own: Path) -> dict:
    """``[sample]`` but ``kind`` and the other kind's keys from a shared file; in the folder's
    own file such a key is an error."""
    mine = (
        {*_DROP_REQUIRED, *_DROP_OPTIONAL}
        if kind == "drop"
        else {*_SAMPLE_REQUIRED, *_SAMPLE_OPTIONAL}
    )
    other = {*_SAMPLE_REQUIRED, *_SAMPLE_OPTIONAL, *_DROP_REQUIRED, *_DROP_OPTIONAL} - mine
    for key, (_, path) in smp.items():
        if key in other and path == own:
            takes = f'[sample] kind = "{kind}" takes {sorted(mine)}'
            raise ConfigError(f"{path}: [sample] {key} is not a key of a {kind} ({takes})")
    return {k: e for k, e in smp.items() if k != "kind" and k not in other}


def _drop_sample(smp: dict[str, tuple[Any, Path]], paths: list[Path]) -> DropSample:
    """The ``[sample]`` table of a liquid drop, checked: the drop must be lighter."""
    _check_unknown(smp, "sample", {*_DROP_REQUIRED, *_DROP_OPTIONAL})
    values: dict[str, float] = {}
    for key in _DROP_REQUIRED:
        values[key] = _number(_required(smp, "sample", key, paths), "sample", key)
    for key in _DROP_OPTIONAL:
        if key in smp:
            values[key] = _number(smp[key], "sample", key, positive=key == "capillary_diameter_mm")
    if values.get("rho_err_kg_m3", 0.0) < 0:
        raise ConfigError(f"{smp['rho_err_kg_m3'][1]}: [sample] rho_err_kg_m3 must be >= 0")
    sample = DropSample(**values)
    if sample.delta_rho_kg_m3 <= 0:
        files = sorted({str(smp[k][1]) for k in _DROP_REQUIRED})
        raise ConfigError(
            f"{' and '.join(files)}: [sample] rho_drop_kg_m3 ({sample.rho_drop_kg_m3:g}) must be "
            f"below rho_fluid_kg_m3 ({sample.rho_fluid_kg_m3:g}): only a drop lighter than the "
            "outer fluid is held on the axis of a spinning drop tensiometer"
        )
    return sample


def _videos(entries: dict[str, tuple[Any, Path]]) -> tuple[dict[str, float], dict[str, float]]:
    """``[videos]``: name -> rpm, and name -> start time for entries ``{rpm, start_s}``."""
    videos, starts = {}, {}
    for name, (value, path) in entries.items():
        if not isinstance(value, dict):
            videos[name] = _number((value, path), "videos", f'"{name}"')
            continue
        table = {k: (v, path) for k, v in value.items()}
        _check_unknown(table, f'videos."{name}"', _VIDEO_KEYS)
        videos[name] = _number(_required(table, f'videos."{name}"', "rpm", [path]), "videos", name)
        if "start_s" in table:
            starts[name] = _number(table["start_s"], f'videos."{name}"', "start_s", positive=False)
    return videos, starts


def _model(entries: dict[str, tuple[Any, Path]]) -> ModelSettings:
    """``[model]``: ``law`` (a name of ``solver.LAWS`` or "auto") and fixed law parameters."""
    owner, laws = {p.name: n for n, law in LAWS.items() for p in law.parameters}, (*LAWS, "auto")
    _check_unknown(entries, "model", {"law", *owner})
    law, path = entries.get("law", (None, None))
    if law is not None and law not in laws:
        raise ConfigError(f"{path}: [model] law must be one of {laws}, got {law!r}")
    params = {k: _number(e, "model", k, positive=False) for k, e in entries.items() if k != "law"}
    for key in params:
        if law not in ("auto", owner[key]):
            where = f"{entries[key][1]}: [model] {key}"
            raise ConfigError(f"{where} is a parameter of {owner[key]}, not of law = {law!r}")
    return ModelSettings(law=law, law_params=params)


def load_experiment(
    bead_dir: str | Path,
    top_dir: str | Path | None = None,
    *,
    shared_file: str | Path | None = None,
) -> Experiment:
    """Read and validate the settings of the bead in ``bead_dir``.

    Parameters
    ----------
    bead_dir : path
        Folder of the bead's recordings; its ``experiment.toml`` (if any) has the last word.
    top_dir : path, optional
        The ``video_dir/`` above ``bead_dir`` whose ``experiment.toml`` (if any) is shared by all
        beads. Ignored when it is ``bead_dir`` itself.
    shared_file : path, optional
        A settings file of any name shared by all beads, read instead of
        ``top_dir/experiment.toml`` (e.g. ``sdt-analyze --config FILE``); messages name it.
        It must exist. Ignored when it is ``bead_dir``'s own ``experiment.toml``.

    Returns
    -------
    Experiment

    Raises
    ------
    ConfigError
        No ``experiment.toml`` at all, invalid TOML, a missing, unknown or malformed key (the
        message names the file and the key), a bead or drop not lighter than the fluid, a
        ``shared_file`` that is not a file.
    ValueError
        Both ``top_dir`` and ``shared_file`` given.
    """
    paths = _settings_files(Path(bead_dir), top_dir, shared_file)
    merged = _merge([(p, _read_toml(p)) for p in paths])
    optics = _optics(merged["optics"], paths)
    kind = _kind(merged["sample"])
    entries = _own_keys(merged["sample"], kind, paths[-1])
    sample = _drop_sample(entries, paths) if kind == "drop" else _sample(entries, paths)
    if kind == "bead" and optics.imaging != "fluorescence":
        raise ConfigError(
            f"{merged['optics']['imaging'][1]}: [optics] imaging = {optics.imaging!r} is for "
            'liquid drops ([sample] kind = "drop"); a bead is measured in fluorescence'
        )
    videos, starts = _videos(merged["videos"])
    exclude, skip = _recordings(merged["recordings"])
    return Experiment(
        optics=optics,
        sample=sample,
        videos=videos,
        sources=tuple(paths),
        exclude=exclude,
        skip_frames=skip,
        start_times_s=starts,
        model=_model(merged["model"]),
    )
