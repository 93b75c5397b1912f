"""Exports of solved photos for other tools: a COLMAP text model and an OpenDroneMap
``gcp_list.txt``.

Both are built from RESULT.json records (``docs/result.schema.json``), so they can be
rebuilt from a flight's result files at any time. One CRS serves the whole export; photos
solved in another CRS are transferred to it (:func:`georeg.geo.crs.transfer_pose`).

COLMAP (``cameras.txt``, ``images.txt``, ``points3D.txt``; https://colmap.github.io/format.html)
    COLMAP's world is Cartesian: x, y, z in one unit, projected through each camera as they
    are. So the world frame is the first photo's CRS only when that is metric, conformal and
    true to scale at the photo (:func:`georeg.geo.crs.working_crs`: UTM, state plane,
    national grids), else the frame the photos were solved in (RESULT.json's
    ``working_crs``, the UTM zone; :func:`cartesian_frame`); ``images.txt``'s header names
    it. (In Web Mercator the model would be 1/cos(latitude) too large horizontally but not
    vertically.) World coordinates are the frame's x, y, z (metres). Each image has its
    world-to-camera rotation as the quaternion ``QW QX QY QZ`` (Hamilton, ``QW >= 0``) and
    translation ``t = -R C``, so that ``x_cam = R X + t``: georeg's and COLMAP's camera frames
    agree (x right, y down, z forward). One camera for the flight: ``PINHOLE`` without distortion,
    ``OPENCV`` (k1, k2, p1, p2) or ``FULL_OPENCV`` (k3 as well; k4..k6 = 0), whose radial and
    tangential terms are georeg's (:class:`georeg.Distortion`). COLMAP's pixel origin is the
    corner of the image, georeg's the centre of the first pixel: the principal point (and
    every image point) is shifted by +0.5. Each image lists its inlier landmarks as 2-D
    points (``POINT3D_ID -1``); ``points3D.txt`` is empty.

OpenDroneMap ``gcp_list.txt`` (https://docs.opendronemap.org/gcp/)
    The first line names the CRS (``EPSG:<code>`` when it has one, else a PROJ string); then
    one line per inlier landmark of each photo: ``geo_x geo_y geo_z im_x im_y image_name
    gcp_name``, tab-separated. Pixel coordinates are OpenSfM's (the centre of the first
    pixel is 0, as georeg's). ``gcp_name`` is ``<photo stem>:<landmark id>``.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .camera import Camera, Pose
from .errors import InputError
from .formats import atomic_write

__all__ = [
    "crs_from_wkt",
    "cartesian_frame",
    "colmap_camera",
    "colmap_quaternion",
    "write_colmap",
    "write_odm_gcp_list",
    "poses",
]


@functools.lru_cache(maxsize=64)
def crs_from_wkt(wkt: str) -> Any:
    """:func:`georeg.geo.crs.parse_crs` of a RESULT.json's ``crs.wkt``, cached (a flight has
    one or two CRSs and thousands of photos)."""
    from .geo.crs import parse_crs

    return parse_crs(wkt)


def colmap_camera(camera: Camera) -> tuple[str, int, int, list[float]]:
    """COLMAP's model name, width, height and parameters of ``camera``.

    Parameters
    ----------
    camera : Camera
        Must know its size.

    Returns
    -------
    (model, width, height, params)
    """
    if camera.size is None:
        raise InputError("camera: the COLMAP export needs the image size")
    w, h = (int(v) for v in camera.size)
    cx, cy = camera.pp[0] + 0.5, camera.pp[1] + 0.5
    d = camera.dist
    if d.is_zero:
        return "PINHOLE", w, h, [camera.fx, camera.fy, cx, cy]
    if d.k3 == 0.0:
        return "OPENCV", w, h, [camera.fx, camera.fy, cx, cy, d.k1, d.k2, d.p1, d.p2]
    params = [camera.fx, camera.fy, cx, cy, d.k1, d.k2, d.p1, d.p2, d.k3, 0.0, 0.0, 0.0]
    return "FULL_OPENCV", w, h, params


def colmap_quaternion(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(QW, QX, QY, QZ)`` of a rotation matrix (Hamilton convention, ``QW >= 0``)."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(R, dtype=float)).as_quat()
    q = np.array([w, x, y, z], dtype=float)
    return -q if q[0] < 0 else q


def cartesian_frame(results: Sequence[tuple[str, dict[str, Any]]]) -> Any:
    """The CRS in which a flight's poses can be used as a Cartesian frame (COLMAP's world,
    Orthority's exterior parameters): the first photo's CRS when it is metric, conformal
    and true to scale at the photo (:func:`georeg.geo.crs.working_crs`), else the frame it
    was solved in (its ``working_crs``; the UTM zone of the photo for a file without one).

    Parameters
    ----------
    results : sequence of (photo name, RESULT.json dict)
        Solved photos.

    Returns
    -------
    pyproj.CRS
    """
    from .geo.crs import working_crs

    if not results:
        raise InputError("no solved photo to export")
    d = results[0][1]
    crs = crs_from_wkt(d["crs"]["wkt"])
    c = d["center"]
    frame = working_crs(crs, float(c["x"]), float(c["y"]))
    if frame.equals(crs):
        return crs
    w = d.get("working_crs")
    if isinstance(w, dict) and w.get("wkt"):
        return crs_from_wkt(w["wkt"])
    return frame


def poses(
    results: Sequence[tuple[str, dict[str, Any]]], crs: Any = None
) -> tuple[Any, list[tuple[str, Pose, NDArray[np.float64], NDArray[np.float64], list[str]]]]:
    """Each solved photo's pose and inlier landmarks in one CRS (default the first photo's).

    Parameters
    ----------
    results : sequence of (photo name, RESULT.json dict)
        Solved photos (``status: "ok"``).
    crs : CRS-like, optional
        The CRS to give them in (e.g. :func:`cartesian_frame`).

    Returns
    -------
    crs : pyproj.CRS
    items : list of (photo, Pose, X (n, 3), uv (n, 2), landmark ids)
        ``Pose`` maps the CRS's x, y, z to the camera; ``uv`` in georeg's pixels.
    """
    from .geo.crs import parse_crs, transfer_pose, transform_points
    from .rotation import rotation_from_hpr

    if not results:
        raise InputError("no solved photo to export")
    crs = crs_from_wkt(results[0][1]["crs"]["wkt"]) if crs is None else parse_crs(crs)
    items = []
    for photo, d in results:
        src = crs_from_wkt(d["crs"]["wkt"])
        c = d["center"]
        center = np.array([c["x"], c["y"], c["z"]], dtype=float)
        hpr = (float(d["heading_deg"]), float(d["pitch_deg"]), float(d["roll_deg"]))
        center, hpr = transfer_pose(center, hpr, src, crs)
        pose = Pose(rotation_from_hpr(*hpr), center)
        lms = [m for m in d.get("landmarks", []) if m.get("inlier") and "u_px" in m]
        X = np.array([[m["x"], m["y"], m["z"]] for m in lms], dtype=float).reshape(-1, 3)
        if len(X) and not src.equals(crs):
            x, y = transform_points(src, crs, X[:, 0], X[:, 1])
            X = np.stack([np.asarray(x), np.asarray(y), X[:, 2]], axis=1)
        uv = np.array([[m["u_px"], m["v_px"]] for m in lms], dtype=float).reshape(-1, 2)
        items.append((photo, pose, X, uv, [str(m["id"]) for m in lms]))
    return crs, items


def write_colmap(
    out_dir: str | Path, results: Sequence[tuple[str, dict[str, Any]]], camera: Camera
) -> None:
    """Write a COLMAP text model (``cameras.txt``, ``images.txt``, ``points3D.txt``).

    Parameters
    ----------
    out_dir : str or Path
        An existing folder.
    results : sequence of (photo name, RESULT.json dict)
        Solved photos.
    camera : Camera
        The flight's camera (camera 1 of the model).
    """
    out = Path(out_dir)
    model, w, h, params = colmap_camera(camera)
    frame, items = poses(results, cartesian_frame(results))
    code = frame.to_epsg()
    frame_name = f"{frame.name} (EPSG:{code})" if code is not None else str(frame.name)
    cams = (
        "# Camera list with one line of data per camera:\n"
        "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        "# Number of cameras: 1\n"
        f"1 {model} {w} {h} " + " ".join(repr(float(p)) for p in params) + "\n"
    )
    lines = [
        "# Image list with two lines of data per image:",
        "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME",
        "#   POINTS2D[] as (X, Y, POINT3D_ID)",
        f"# Number of images: {len(items)}, written by georeg",
        f"# World frame: {frame_name}, x, y, z in metres (conformal, true to scale)",
    ]
    for i, (photo, pose, _, uv, _ids) in enumerate(items, start=1):
        if any(ch.isspace() for ch in photo):
            raise InputError(f"{photo!r}: COLMAP image names cannot contain spaces")
        q, t = colmap_quaternion(pose.R), pose.t
        lines.append(" ".join([str(i), *(repr(float(v)) for v in (*q, *t)), "1", photo]))
        lines.append(" ".join(f"{float(u) + 0.5!r} {float(v) + 0.5!r} -1" for u, v in uv))
    with atomic_write(out / "cameras.txt") as fh:
        fh.write(cams)
    with atomic_write(out / "images.txt") as fh:
        fh.write("\n".join(lines) + "\n")
    with atomic_write(out / "points3D.txt") as fh:
        fh.write(
            "# 3D point list with one line of data per point:\n"
            "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
            "# Number of points: 0, mean track length: 0\n"
        )


def odm_crs_header(crs: Any) -> str:
    """The first line of ``gcp_list.txt``: ``EPSG:<code>``, else the CRS's PROJ string."""
    from .geo.crs import horizontal_crs, parse_crs

    c = parse_crs(crs)
    h = horizontal_crs(c)
    code = h.to_epsg()
    if code is not None:
        return f"EPSG:{code}"
    # ODM wants a PROJ string here; pyproj warns on every conversion to one ("You will likely
    # lose important projection information"), which would reach the user's terminal once
    # per flight. The horizontal CRS's PROJ string is what the header is meant to carry.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "You will likely lose", UserWarning)
        return str(h.to_proj4())


def write_odm_gcp_list(path: str | Path, results: Sequence[tuple[str, dict[str, Any]]]) -> None:
    """Write OpenDroneMap's ``gcp_list.txt`` of the photos' inlier landmarks.

    Parameters
    ----------
    path : str or Path
    results : sequence of (photo name, RESULT.json dict)
        Solved photos.
    """
    crs, items = poses(results)
    lines = [odm_crs_header(crs)]
    for photo, _, X, uv, ids in items:
        if any(ch.isspace() for ch in photo):
            raise InputError(f"{photo!r}: gcp_list.txt image names cannot contain spaces")
        stem = Path(photo).stem
        for (x, y, z), (u, v), ident in zip(X, uv, ids, strict=True):
            lines.append(
                "\t".join(
                    [
                        repr(float(x)),
                        repr(float(y)),
                        repr(float(z)),
                        repr(float(u)),
                        repr(float(v)),
                        photo,
                        f"{stem}:{ident}",
                    ]
                )  # fmt: skip
            )
    with atomic_write(path) as fh:
        fh.write("\n".join(lines) + "\n")
