"""Hidden-like bead recordings for the contour fit, with optics independent of sdt-synth's.

    PYTHONPATH=. python tools/contour_hidden.py OUT [CASE ...] [--mesh fine] [--frames 12]

Each case is a bead folder (``experiment.toml``, one recording per speed, ``truth.json``): the
bead's shape is the DOLFINx forward model's (``solver.sweep``, by default on the "fine" mesh,
finer than the model table's), its image is drawn here from that contour by another optical
model than ``sdt_pipeline.synth``'s (which integrates a fluorescent path length per pixel and
blurs it with a Gaussian):

- projection: a uniformly bright silhouette (``step``), a saturating emitter (``saturating``:
  1 - exp(-path / 80 µm)) or a stained shell (``rim``); the across-axis coordinate magnified by
  n (the capillary's lens), area coverage by supersampling (``supersample``) or point-sampled
  (pixel-locking);
- blur: a defocus disk (``disk_um`` radius) and/or a Moffat spot (``moffat_um``, beta 2.5);
- camera: vignetting, a gamma response, background, Poisson and read noise, hot pixels,
  satellites (small beads beside the bead), 8- or 16-bit, a colour MJPG (green dye) or a
  16-bit TIFF stack.

After writing, each folder is analysed with ``sdt-analyze`` (as a user would: no ``--method``)
and the G0 and Gamma found are printed against the truth with their sigma-distance.
The cases ``H1``, ``H2``, ``H3`` are the issue's bar ``analyze-contour`` stand-ins,
``H1series`` the whole H1 series (8 speeds); ``MR`` a Mooney-Rivlin bead (c2 = 0.3); ``N1``,
``N2``, ``N3`` further optics (a check of the edge calibration on optics it was not built on).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import tifffile
from scipy.interpolate import CubicSpline

import solver


@dataclass(frozen=True)
class Look:
    """The optics of a case (see the module docstring)."""

    projection: str = "step"  # step | saturating | rim
    supersample: int = 4  # 1: point-sampled (pixel-locking)
    disk_um: float = 0.0  # defocus disk radius
    moffat_um: float = 3.0  # Moffat spot half width at half maximum
    gamma: float = 1.0
    vignetting: float = 0.0  # relative fall-off at the frame's corner
    background: float = 0.06
    amplitude: float = 0.8
    full_well: float = 4000.0  # electrons at full scale (Poisson noise)
    read_noise: float = 0.004  # of full scale
    hot_pixels: float = 0.0  # fraction of pixels stuck bright
    satellites: int = 0
    fmt: str = "tiff16"  # tiff16 | mjpg | tiff8
    jitter_px: float = 0.7


@dataclass(frozen=True)
class Case:
    """A bead: its truth, optics and speeds."""

    name: str
    G0_Pa: float
    Gamma_mN_m: float
    rpms: tuple[float, ...]
    look: Look = field(default_factory=Look)
    R0_um: float = 800.0
    rho_bead: float = 997.0
    rho_fluid: float = 1900.0
    pixel_size_um: float = 2.3
    n: float = 1.299
    law: str = "neo-hookean"
    law_params: dict = field(default_factory=dict)
    frames: int = 12
    seed: int = 1


CASES = {
    "H1": Case(
        "H1",
        8.3,
        30.0,
        (12000,),
        Look(projection="step", disk_um=2.0, moffat_um=2.5, fmt="mjpg"),
    ),
    "H2": Case(
        "H2",
        16.35,
        25.0,
        (12000,),
        Look(projection="saturating", supersample=1, moffat_um=4.0, fmt="tiff16"),
        pixel_size_um=3.0,
        seed=2,
    ),
    "H3": Case(
        "H3",
        7.33,
        25.0,
        (11000,),
        Look(
            projection="rim",
            disk_um=5.0,
            moffat_um=2.0,
            gamma=0.6,
            vignetting=0.35,
            full_well=1500.0,
            read_noise=0.01,
            hot_pixels=2e-4,
            satellites=3,
            fmt="tiff8",
        ),
        R0_um=750.0,
        pixel_size_um=2.6,
        seed=3,
    ),
}
# Further optics, not used to build the edge calibration (image/edge_offset.py): a silhouette
# with a wide blur on 2 um pixels, a supersampled saturating emitter in colour MJPG, a stained
# shell on 16 bits (docs/contour.md: rendered with --mesh table).
CASES["N1"] = Case(
    "N1",
    10.0,
    35.0,
    (11000,),
    Look(projection="step", disk_um=3.0, moffat_um=3.5, fmt="tiff8"),
    R0_um=750.0,
    pixel_size_um=2.0,
    seed=11,
)
CASES["N2"] = Case(
    "N2",
    12.0,
    20.0,
    (13000,),
    Look(projection="saturating", disk_um=1.0, moffat_um=2.0, fmt="mjpg"),
    pixel_size_um=2.5,
    seed=12,
)
CASES["N3"] = Case("N3", 8.3, 30.0, (12000,), Look(projection="rim", moffat_um=3.0), seed=13)
CASES["H1series"] = replace(
    CASES["H1"],
    name="H1series",
    rpms=(6000, 7500, 9000, 10000, 11000, 12000, 13500, 15000),
    frames=6,
)
CASES["MR"] = replace(
    CASES["H1"],
    name="MR",
    G0_Pa=8.0,
    law="mooney-rivlin",
    law_params={"c2": 0.3},
    look=Look(projection="step", moffat_um=2.5, fmt="tiff16"),
)


def omega(rpm: float) -> float:
    return rpm * math.pi / 30.0


def fe_contours(case: Case, mesh: str) -> list[np.ndarray]:
    """The FE contours (r, z) in µm, one per speed (DOLFINx; ``mesh="table"``: the shipped
    neo-Hookean table's interpolated contours, for tests without DOLFINx)."""
    drho = case.rho_fluid - case.rho_bead
    R0 = case.R0_um * 1e-6
    beta = case.Gamma_mN_m * 1e-3 / (case.G0_Pa * R0)
    alphas = [drho * R0**2 * omega(r) ** 2 / case.G0_Pa for r in case.rpms]
    if mesh == "table":
        table = solver.load_table()
        return [np.asarray(table.contour(a, beta), float) * case.R0_um for a in alphas]
    states = solver.sweep(beta, alphas, law=case.law, mesh=mesh, law_params=case.law_params)
    return [np.asarray(s.contour_rz, float) * case.R0_um for s in states]


def _radius_of_z(contour_um: np.ndarray):
    """r(z) of the bead (µm), a spline through the FE contour (z from 0 to the pole)."""
    c = contour_um[np.argsort(contour_um[:, 1])]
    z, idx = np.unique(c[:, 1], return_index=True)
    r = c[idx, 0]
    zmax = float(z.max())

    def rz(zq):
        zq = np.abs(zq)
        out = np.interp(zq, z, r)
        return np.where(zq <= zmax, out, 0.0)

    return rz, zmax


def _outline_polygon(contour_um: np.ndarray, n: float) -> np.ndarray:
    """The apparent outline (along, across) µm: the quarter contour mirrored, across times n."""
    c = contour_um
    t = np.linspace(0, 1, len(c))
    dense = np.linspace(0, 1, 40 * len(c))
    r, z = CubicSpline(t, c[:, 0])(dense), CubicSpline(t, c[:, 1])(dense)
    phi = np.arctan2(r * n, z)
    order = np.argsort(phi)
    q = np.column_stack([z[order], n * r[order]])  # from the pole (phi 0) to the equator
    full = np.vstack([q, q[::-1] * [-1, 1], q * [-1, -1], q[::-1] * [1, -1]])
    return full


def _coverage(poly_px: np.ndarray, shape: tuple[int, int], ss: int) -> np.ndarray:
    """Area coverage (ss > 1) or point samples (ss = 1) of a polygon (col, row) px."""
    rows, cols = shape
    mask = np.zeros((rows * ss, cols * ss), np.uint8)
    pts = np.round((poly_px * ss + (ss - 1) / 2.0) * 16).astype(np.int32)  # 4 shift bits
    cv2.fillPoly(mask, [pts.reshape(-1, 1, 2)], 255, lineType=cv2.LINE_8, shift=4)
    if ss == 1:
        return mask / 255.0
    return cv2.resize(mask.astype(np.float32) / 255.0, (cols, rows), interpolation=cv2.INTER_AREA)


def _path_image(contour_um, centre, theta, shape, px, n, ss, shell_um=None, lam_um=80.0):
    """The saturating emitter or the stained shell, sampled on an ss x ss grid per pixel."""
    rows, cols = shape
    rz, _ = _radius_of_z(contour_um)
    off = (np.arange(ss) + 0.5) / ss - 0.5
    acc = np.zeros(shape)
    rr, cc = np.mgrid[0:rows, 0:cols].astype(float)
    for dr in off:
        for dc in off:
            y = (rr + dr - centre[0]) * px  # across, apparent
            x = (cc + dc - centre[1]) * px  # along
            a = x * math.cos(theta) + y * math.sin(theta)
            b = -x * math.sin(theta) + y * math.cos(theta)
            r = rz(a)
            yt = b / n
            path = 2 * np.sqrt(np.clip(r**2 - yt**2, 0, None))
            if shell_um is None:
                acc += 1 - np.exp(-path / lam_um)
            else:
                inner = 2 * np.sqrt(np.clip((r - shell_um) ** 2 - yt**2, 0, None))
                acc += np.clip((path - inner) / (4 * shell_um), 0, 1)
    return acc / ss**2


def _kernel(look: Look, px: float) -> np.ndarray:
    """The blur: a defocus disk convolved with a Moffat spot (pixels)."""
    half = math.ceil(4 * (look.disk_um + 3 * look.moffat_um) / px) + 1
    y, x = np.mgrid[-half : half + 1, -half : half + 1] * px
    k = np.zeros(x.shape)
    k[half, half] = 1.0
    if look.moffat_um > 0:
        a = look.moffat_um / math.sqrt(2 ** (1 / 2.5) - 1)
        k = (1 + (x**2 + y**2) / a**2) ** -2.5
    if look.disk_um > 0:
        sub = np.zeros((8 * x.shape[0], 8 * x.shape[1]))
        yy, xx = np.mgrid[0 : sub.shape[0], 0 : sub.shape[1]]
        d = np.hypot((yy + 0.5) / 8 - (half + 0.5), (xx + 0.5) / 8 - (half + 0.5)) * px
        disk = cv2.resize((d <= look.disk_um).astype(np.float32), x.shape[::-1], cv2.INTER_AREA)
        k = cv2.filter2D(k, -1, disk / disk.sum(), borderType=cv2.BORDER_CONSTANT)
    return k / k.sum()


def render(case: Case, contour_um: np.ndarray, shape, rng) -> list[np.ndarray]:
    """The frames of one speed, floats in [0, 1] of full scale."""
    look, px, n = case.look, case.pixel_size_um, case.n
    k = _kernel(look, px)
    rows, cols = shape
    rr, cc = np.mgrid[0:rows, 0:cols]
    rad = np.hypot((rr - rows / 2) / (rows / 2), (cc - cols / 2) / (cols / 2)) / math.sqrt(2)
    vign = 1 - look.vignetting * rad**2
    sats = [
        (rng.choice([25.0, rows - 25.0]), rng.uniform(0.2, 0.8) * cols, rng.uniform(12, 30))
        for _ in range(look.satellites)
    ]
    hot = rng.random(shape) < look.hot_pixels
    frames = []
    for _ in range(case.frames):
        centre = (
            rows / 2 + rng.normal(0, look.jitter_px) + rng.uniform(-0.5, 0.5),
            cols / 2 + rng.normal(0, look.jitter_px) + rng.uniform(-0.5, 0.5),
        )
        theta = rng.normal(0, 0.002)
        if look.projection == "step":
            poly = _outline_polygon(contour_um, n)
            rot = np.array(
                [[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]
            )
            xy = poly @ rot.T / px  # (along, across) px
            img = _coverage(
                np.column_stack([xy[:, 0] + centre[1], xy[:, 1] + centre[0]]),
                shape,
                look.supersample,
            )
        else:
            shell = 6.0 if look.projection == "rim" else None
            img = _path_image(contour_um, centre, theta, shape, px, n, look.supersample, shell)
            img = img / max(img.max(), 1e-9)
        for r0, c0, rad_um in sats:
            d = np.hypot(rr - r0, cc - c0) * px
            img = np.maximum(img, np.clip((rad_um - d) / px + 0.5, 0, 1))
        img = cv2.filter2D(img, -1, k, borderType=cv2.BORDER_REFLECT)
        sig = look.background + look.amplitude * vign * img
        sig = rng.poisson(np.clip(sig, 0, None) * look.full_well) / look.full_well
        sig = sig + rng.normal(0, look.read_noise, shape)
        sig = np.clip(sig, 0, 1) ** look.gamma
        sig[hot] = 1.0
        frames.append(sig)
    return frames


def _write_recording(folder: Path, name: str, frames: list[np.ndarray], fmt: str) -> str:
    if fmt == "mjpg":
        rows, cols = frames[0].shape
        path = folder / f"{name}.avi"
        w = cv2.VideoWriter(
            str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"MJPG"), 25, (cols, rows), True
        )
        if not w.isOpened():
            w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25, (cols, rows), True)
        for f in frames:
            g = np.round(255 * f).astype(np.uint8)
            bgr = np.dstack([np.round(0.12 * g), g, np.round(0.3 * g)]).astype(np.uint8)
            w.write(bgr)
        w.release()
        return path.name
    depth = 65535 if fmt == "tiff16" else 255
    dtype = np.uint16 if fmt == "tiff16" else np.uint8
    stack = np.stack([np.round(depth * f).astype(dtype) for f in frames])
    path = folder / f"{name}.tif"
    tifffile.imwrite(path, stack, photometric="minisblack")
    return path.name


def write_case(case: Case, out: Path, mesh: str) -> Path:
    """The case's folder (recordings, experiment.toml, truth.json)."""
    folder = out / case.name
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(case.seed)
    contours = fe_contours(case, mesh)
    big = max(float(c[:, 1].max()) for c in contours)
    wide = max(float(c[:, 0].max()) for c in contours) * case.n
    shape = (2 * int(wide / case.pixel_size_um + 60), 2 * int(big / case.pixel_size_um + 80))
    videos = {}
    for rpm, c in zip(case.rpms, contours, strict=True):
        name = f"{case.name}_{rpm:.0f}rpm"
        videos[_write_recording(folder, name, render(case, c, shape, rng), case.look.fmt)] = rpm
    toml = [
        "# Hidden-like bead (tools/contour_hidden.py); truth in truth.json",
        "[optics]",
        f"pixel_size_um = {case.pixel_size_um!r}",
        f"refractive_index = {case.n!r}",
        'axis = "horizontal"',
        "",
        "[sample]",
        f"rho_bead_kg_m3 = {case.rho_bead!r}",
        f"rho_fluid_kg_m3 = {case.rho_fluid!r}",
        f"R0_um = {case.R0_um!r}",
        "R0_err_um = 10.0",
        "",
        "[videos]",
        *[f'"{k}" = {v:g}' for k, v in videos.items()],
    ]
    (folder / "experiment.toml").write_text("\n".join(toml) + "\n")
    drho = case.rho_fluid - case.rho_bead
    R0 = case.R0_um * 1e-6
    truth = {
        "G0_Pa": case.G0_Pa,
        "Gamma_mN_m": case.Gamma_mN_m,
        "R0_um": case.R0_um,
        "law": case.law,
        "law_params": case.law_params,
        "rpm": list(case.rpms),
        "aspect_ratio": [float(c[:, 1].max() / (c[:, 0].max())) for c in contours],
        "alpha": [drho * R0**2 * omega(r) ** 2 / case.G0_Pa for r in case.rpms],
        "beta": case.Gamma_mN_m * 1e-3 / (case.G0_Pa * R0),
        "mesh": mesh,
        "look": case.look.__dict__,
    }
    (folder / "truth.json").write_text(json.dumps(truth, indent=1))
    return folder


def judge(folder: Path, result_dir: Path) -> str:
    """One line: status, G0 and Gamma against the truth (relative error and sigma-distance)."""
    truth = json.loads((folder / "truth.json").read_text())
    path = result_dir / folder.name / "fit.json"
    if not path.exists():
        return f"{folder.name}: no fit.json (see {result_dir}/summary.csv)"
    fit = json.loads(path.read_text())
    if "G0_Pa" not in fit or fit.get("G0_Pa") is None:
        return f"{folder.name}: {fit.get('status')}: {fit.get('error', fit.get('message'))}"
    out = [f"{folder.name}: {fit['status']} ({fit.get('method')}, {fit.get('law')})"]
    for key, tkey, err in (
        ("G0_Pa", "G0_Pa", "G0_err_Pa"),
        ("Gamma_mN_m", "Gamma_mN_m", "Gamma_err_mN_m"),
    ):
        v, e, t = fit[key], fit[err], truth[tkey]
        out.append(f"{key} {v:.4g} ± {e:.2g} (truth {t:g}, {v / t - 1:+.1%}, {(v - t) / e:+.2f}σ)")
    return "; ".join(out)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("out", type=Path)
    p.add_argument("cases", nargs="*", default=["H1", "H2", "H3", "H1series"])
    p.add_argument("--mesh", default="fine")
    p.add_argument("--frames", type=int)
    p.add_argument("--no-render", action="store_true", help="analyse the folders already there")
    p.add_argument("--analyze-args", default="--no-fem", help="extra sdt-analyze arguments")
    p.add_argument("--res", default="res", help="results folder under OUT (default: res)")
    a = p.parse_args(argv)
    folders = []
    for name in a.cases:
        case = CASES[name] if a.frames is None else replace(CASES[name], frames=a.frames)
        folder = a.out / "in" / name
        if not a.no_render:
            folder = write_case(case, a.out / "in", a.mesh)
        folders.append(folder)
    exe = Path(sys.executable).with_name("sdt-analyze")
    res = a.out / a.res
    for folder in folders:
        subprocess.run(
            [str(exe), str(folder), "--out", str(res / folder.name), *a.analyze_args.split()],
            check=False,
        )
        print(judge(folder, res / folder.name), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
