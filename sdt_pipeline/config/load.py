"""Reading ``experiment.toml`` files (a bead folder's and the shared one above it) into an
:class:`~sdt_pipeline.config.settings.Experiment`; every problem a
:class:`~sdt_pipeline.errors.ConfigError` naming the file and the key (the layout: the
:mod:`sdt_pipeline.config` docstring)."""

from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

from sdt_pipeline.config.ranges import check_error_size, check_plausible
from sdt_pipeline.config.run import (
    LOG_KEYS,
    RUN_VIDEO_KEYS,
    THERMAL_KEYS,
    RunSource,
    log_format,
    run_source,
    thermal_densities,
)
from sdt_pipeline.config.settings import (
    AXIS_CHOICES,
    CONFIG_NAME,
    IMAGING_CHOICES,
    SAMPLE_KINDS,
    DropSample,
    Experiment,
    FrameSkip,
    Instrument,
    ModelSettings,
    Optics,
    Sample,
)
from sdt_pipeline.errors import ConfigError
from solver.laws import LAWS

__all__ = ["declared_kind", "load_experiment", "settings_files"]

_OPTICS_KEYS = {
    "pixel_size_um",
    "refractive_index",
    "axis",
    "roi_px",
    "imaging",
    "fps",
    "pixel_size_err_um",
    "refractive_index_err",
    "camera_gamma",
}
_DROP_REQUIRED = ("rho_drop_kg_m3", "rho_fluid_kg_m3")
_DROP_OPTIONAL = ("rho_err_kg_m3", "capillary_diameter_mm", "temperature_C")
_VIDEO_KEYS = {"rpm", "start_s", *RUN_VIDEO_KEYS}
_RECORDINGS_KEYS = {"exclude", "skip_frames"}
_SAMPLE_REQUIRED = ("rho_bead_kg_m3", "rho_fluid_kg_m3")
_SAMPLE_OPTIONAL = (
    "rho_err_kg_m3",
    "R0_um",
    "R0_err_um",
    "capillary_diameter_mm",
    "temperature_C",
)
_INSTRUMENT_KEYS = {"rpm_rel_err"}
_TABLES = ("optics", "sample", "videos", "recordings", "model", "instrument", "log")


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
            close = difflib.get_close_matches(key, _TABLES, n=1, cutoff=0.6)
            hint = f"did you mean [{close[0]}]? " if close else ""
            raise ConfigError(f"{path}: unknown table or key '{key}' ({hint}expected {_TABLES})")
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


def _number(
    entry: tuple[Any, Path],
    table: str,
    key: str,
    *,
    positive: bool = True,
    range_key: str | None = None,
) -> float:
    """A number of the settings, checked: finite, positive (unless told), and plausible for
    its key (``range_key``, default ``key``: :mod:`sdt_pipeline.config.ranges`)."""
    value, path = entry
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: [{table}] {key} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or (positive and value <= 0):
        raise ConfigError(f"{path}: [{table}] {key} must be a positive number, got {value:g}")
    if (problem := check_plausible(range_key or key, value, name=key)) is not None:
        raise ConfigError(f"{path}: [{table}] {problem}")
    return value


def _error_sizes(table: str, entries: dict[str, tuple[Any, Path]], values: dict) -> None:
    """Each error key of ``values`` below half the value it is the error of (a percentage
    typed for an error is the likely slip: :func:`~sdt_pipeline.config.ranges.check_error_size`)."""
    for key, error in values.items():
        if key in entries and (problem := check_error_size(key, error, values)) is not None:
            raise ConfigError(f"{entries[key][1]}: [{table}] {problem}")


def _required(table_entries, table: str, key: str, files: list[Path]) -> tuple[Any, Path]:
    if key not in table_entries:
        where = " or ".join(str(p) for p in files)
        raise ConfigError(f"{where}: missing required key [{table}] {key}")
    return table_entries[key]


def _check_unknown(entries, table: str, allowed: set[str]) -> None:
    for key, (_, path) in entries.items():
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1, cutoff=0.7)
            hint = f"did you mean {close[0]}? " if close else ""
            raise ConfigError(
                f"{path}: unknown key [{table}] {key} ({hint}expected one of {sorted(allowed)})"
            )


def settings_files(
    bead_dir: Path, top_dir: str | Path | None, shared_file: str | Path | None
) -> list[Path]:
    """The settings files to read for ``bead_dir``, the shared one first (see
    :func:`load_experiment`).

    Raises
    ------
    ConfigError
        When the bead has none, or a named shared file is missing.
    """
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
    n = _number(n_entry, "optics", "refractive_index")  # >= 1: its plausible range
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
            raise ConfigError(f"{opt[key][1]}: [optics] {key} must be >= 0, got {value:g}")
    _error_sizes("optics", opt, {"pixel_size_um": pixel, "refractive_index": n, **errors})
    gamma = (
        _number(opt["camera_gamma"], "optics", "camera_gamma") if "camera_gamma" in opt else None
    )
    return Optics(
        pixel_size_um=pixel,
        refractive_index=n,
        axis=axis,
        roi_px=roi,
        imaging=imaging,
        fps=fps,
        camera_gamma=gamma,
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
            positive = key not in ("temperature_C", "rho_err_kg_m3")
            values[key] = _number(smp[key], "sample", key, positive=positive)
    _check_density_error(smp, values)
    _error_sizes("sample", smp, values)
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


def _check_density_error(smp: dict[str, tuple[Any, Path]], values: dict) -> None:
    if values.get("rho_err_kg_m3", 0.0) < 0:
        raise ConfigError(f"{smp['rho_err_kg_m3'][1]}: [sample] rho_err_kg_m3 must be >= 0")


def _drop_sample(smp: dict[str, tuple[Any, Path]], paths: list[Path]) -> DropSample:
    """The ``[sample]`` table of a liquid drop, checked: the drop must be lighter."""
    _check_unknown(smp, "sample", {*_DROP_REQUIRED, *_DROP_OPTIONAL})
    values: dict[str, float] = {}
    for key in _DROP_REQUIRED:
        values[key] = _number(_required(smp, "sample", key, paths), "sample", key)
    for key in _DROP_OPTIONAL:
        if key in smp:
            values[key] = _number(smp[key], "sample", key, positive=key == "capillary_diameter_mm")
    _check_density_error(smp, values)
    _error_sizes("sample", smp, values)
    sample = DropSample(**values)
    if sample.delta_rho_kg_m3 <= 0:
        files = sorted({str(smp[k][1]) for k in _DROP_REQUIRED})
        raise ConfigError(
            f"{' and '.join(files)}: [sample] rho_drop_kg_m3 ({sample.rho_drop_kg_m3:g}) must be "
            f"below rho_fluid_kg_m3 ({sample.rho_fluid_kg_m3:g}): only a drop lighter than the "
            "outer fluid is held on the axis of a spinning drop tensiometer"
        )
    return sample


def _videos(
    entries: dict[str, tuple[Any, Path]],
) -> tuple[dict[str, float], dict[str, float], dict[str, RunSource]]:
    """``[videos]``: name -> rpm, name -> start time for entries ``{rpm, start_s}``, and
    name -> :class:`RunSource` for runs (``{rpm_log | schedule, start_s}``)."""
    videos, starts, runs = {}, {}, {}
    for name, (value, path) in entries.items():
        if not isinstance(value, dict):
            videos[name] = _number((value, path), "videos", f'"{name}"', range_key="rpm")
            continue
        table = {k: (v, path) for k, v in value.items()}
        _check_unknown(table, f'videos."{name}"', _VIDEO_KEYS)
        if any(k in value for k in RUN_VIDEO_KEYS):
            runs[name] = run_source(name, value, path)
            continue
        entry = _required(table, f'videos."{name}"', "rpm", [path])
        videos[name] = _number(entry, f'videos."{name}"', "rpm")
        if "start_s" in table:
            starts[name] = _number(table["start_s"], f'videos."{name}"', "start_s", positive=False)
    return videos, starts, runs


def _instrument(entries: dict[str, tuple[Any, Path]]) -> Instrument:
    """``[instrument]``: ``rpm_rel_err`` (default
    :data:`~sdt_pipeline.physics.RPM_RELATIVE_ACCURACY`)."""
    _check_unknown(entries, "instrument", _INSTRUMENT_KEYS)
    if "rpm_rel_err" not in entries:
        return Instrument()
    return Instrument(
        rpm_rel_err=_number(entries["rpm_rel_err"], "instrument", "rpm_rel_err", positive=False)
    )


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


def declared_kind(
    bead_dir: str | Path,
    top_dir: str | Path | None = None,
    *,
    shared_file: str | Path | None = None,
) -> str | None:
    """``"bead"`` or ``"drop"`` as the settings of ``bead_dir`` declare it (``[sample] kind``),
    read even when the settings are otherwise wrong; None when the files cannot be read or
    the kind is not one of :data:`SAMPLE_KINDS` (arguments as :func:`load_experiment`)."""
    try:
        paths = settings_files(Path(bead_dir), top_dir, shared_file)
        merged = _merge([(p, _read_toml(p)) for p in paths])
        return _kind(merged["sample"])
    except (ConfigError, ValueError):
        return None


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
    paths = settings_files(Path(bead_dir), top_dir, shared_file)
    merged = _merge([(p, _read_toml(p)) for p in paths])
    optics = _optics(merged["optics"], paths)
    kind = _kind(merged["sample"])
    thermal = {k: merged["sample"].pop(k) for k in THERMAL_KEYS if k in merged["sample"]}
    entries = _own_keys(merged["sample"], kind, paths[-1])
    sample = _drop_sample(entries, paths) if kind == "drop" else _sample(entries, paths)
    if kind == "bead" and optics.imaging != "fluorescence":
        raise ConfigError(
            f"{merged['optics']['imaging'][1]}: [optics] imaging = {optics.imaging!r} is for "
            'liquid drops ([sample] kind = "drop"); a bead is measured in fluorescence'
        )
    videos, starts, runs = _videos(merged["videos"])
    exclude, skip = _recordings(merged["recordings"])
    _check_unknown(merged["log"], "log", set(LOG_KEYS))
    return Experiment(
        optics=optics,
        sample=sample,
        videos=videos,
        sources=tuple(paths),
        exclude=exclude,
        skip_frames=skip,
        start_times_s=starts,
        model=_model(merged["model"]),
        instrument=_instrument(merged["instrument"]),
        runs=runs,
        log_format=log_format(merged["log"]),
        thermal=thermal_densities(thermal, kind),
    )
