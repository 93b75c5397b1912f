"""A synthetic problem written as the files `georeg resect` reads: a correspondence CSV
(``id,X,Y,Z,x,y[,sigma_px]``) and a camera JSON, for the CLI tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI start-up tests import this without loading the solver
    from georeg.problems import LDProblem


def write_correspondences(
    directory: Path, prob: LDProblem, *, sigma_px: float | None = None, name: str = "corr.csv"
) -> tuple[Path, Path]:
    """Write ``prob``'s correspondences (ids ``L000``, ``L001``, ...) and camera into
    ``directory``; a ``sigma_px`` column when given. Returns (csv path, camera path)."""
    header = "id,X,Y,Z,x,y" + (",sigma_px" if sigma_px is not None else "")
    tail = f",{sigma_px}" if sigma_px is not None else ""
    rows = [header] + [
        f"L{i:03d},{X[0]:.4f},{X[1]:.4f},{X[2]:.4f},{uv[0]:.4f},{uv[1]:.4f}{tail}"
        for i, (X, uv) in enumerate(zip(prob.world, prob.image, strict=True))
    ]
    csv = directory / name
    csv.write_text("\n".join(rows) + "\n")
    cam = directory / "camera.json"
    cam.write_text(json.dumps(prob.camera.to_dict()))
    return csv, cam
