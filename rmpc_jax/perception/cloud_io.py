"""Point-cloud files: ``.npy`` arrays and ``.ply`` vertices, read and written with checks."""

from __future__ import annotations

import pathlib

import numpy as np

_PLY_MAX_LINE = 4096  # bytes; longer PLY header lines are read in pieces


def load_point_cloud(path: str | pathlib.Path) -> np.ndarray:
    """Read a point cloud from ``.npy`` (an (P, 3) array) or ``.ply`` (vertices).

    Returns:
      (P, 3) float32 points.

    Raises:
      ValueError: naming the file, when it is missing, of an unknown format, a PLY file
        without x, y and z vertex properties or with a body that does not match its header,
        or not a (P, 3) array.
    """
    path = pathlib.Path(path)
    if not path.exists():
        raise ValueError(f"path: no such file {str(path)!r}")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        pts = np.load(path, allow_pickle=False)
    elif suffix == ".ply":
        import trimesh

        if _ply_vertex_count(path) == 0:
            pts = np.zeros((0, 3))
        else:
            try:
                obj = trimesh.load(path, process=False)
            except (KeyError, IndexError, ValueError) as e:  # trimesh's errors for bad bodies
                raise ValueError(f"{path.name}: unreadable PLY file: {e}") from None
            pts = np.asarray(obj.vertices)
    else:
        raise ValueError(f"path: unsupported point-cloud format {suffix!r}; known: .npy, .ply")
    pts = np.asarray(pts)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"{path.name}: expected an (P, 3) array of points, got shape {pts.shape}")
    return pts.astype(np.float32)


def _ply_vertex_count(path: pathlib.Path) -> int:
    """Vertex count from a PLY header; raises ``ValueError`` unless vertices have x, y, z."""
    element, counts, props = None, {}, {}
    with path.open("rb") as f:
        if f.readline(_PLY_MAX_LINE).strip() != b"ply":
            raise ValueError(f"{path.name}: not a PLY file (the first line is not 'ply')")
        while True:
            line = f.readline(_PLY_MAX_LINE)
            if not line:
                raise ValueError(f"{path.name}: PLY header has no 'end_header' line")
            words = line.decode("ascii", "replace").split()
            if words == ["end_header"]:
                break
            if len(words) >= 3 and words[0] == "element":
                element = words[1]
                counts[element], props[element] = words[2], []
            elif len(words) >= 3 and words[0] == "property" and element is not None:
                props[element].append(words[-1])
    if "vertex" not in props:
        raise ValueError(f"{path.name}: PLY file has no 'vertex' element")
    for axis in ("x", "y", "z"):
        if axis not in props["vertex"]:
            found = ", ".join(props["vertex"]) or "none"
            raise ValueError(
                f"{path.name}: PLY vertex element has no property {axis!r}; found: {found}"
            )
    if not counts["vertex"].isdigit():
        raise ValueError(f"{path.name}: PLY vertex count {counts['vertex']!r} is not a number")
    return int(counts["vertex"])


def save_point_cloud(path: str | pathlib.Path, points: np.ndarray) -> None:
    """Write points (P, 3) to ``.npy`` or ``.ply``."""
    path = pathlib.Path(path)
    points = np.asarray(points, np.float32)
    if path.suffix.lower() == ".npy":
        np.save(path, points)
    elif path.suffix.lower() == ".ply":
        import trimesh

        trimesh.PointCloud(points).export(path)
    else:
        raise ValueError(f"path: unsupported point-cloud format {path.suffix!r}; known: .npy, .ply")
