"""The triangle mesh that reconstruction builds: :class:`Mesh`."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Mesh"]


@dataclass
class Mesh:
    """A triangle mesh in camera space.

    Parameters
    ----------
    vertices : ndarray of float64, shape (V, 3)
        Vertex positions (camera space of the image it was built from).
    faces : ndarray of int32, shape (F, 3)
        Vertex indices of each triangle.
    """

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self):
        self.vertices = np.ascontiguousarray(self.vertices, np.float64).reshape(-1, 3)
        self.faces = np.ascontiguousarray(self.faces, np.int32).reshape(-1, 3)

    @classmethod
    def empty(cls) -> Mesh:
        """A mesh with no vertices and no faces."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3), np.int32))

    @property
    def is_empty(self) -> bool:
        """True when the mesh has no faces."""
        return len(self.faces) == 0

    @property
    def bounds(self) -> np.ndarray | None:
        """(2, 3) array of the minimum and maximum corner; None when empty."""
        if self.is_empty:
            return None
        from ._kernels import face_bounds

        return face_bounds(self.vertices, self.faces)

    @property
    def face_normals(self) -> np.ndarray:
        """Unit normal of each face, shape (F, 3)."""
        v = self.vertices[self.faces]
        n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def to_trimesh(self):
        """The mesh as a :class:`trimesh.Trimesh` (no merging or repair)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def export(self, path: str | os.PathLike, file_type: str | None = None) -> None:
        """Write the mesh (PLY, OBJ, glTF/GLB, ... by suffix) atomically.

        The file is written next to `path` under a temporary name and renamed,
        so a reader never sees a half-written mesh.
        """
        import tempfile  # only here: every reshadow builds meshes, few export them

        path = Path(path)
        file_type = file_type or path.suffix.lstrip(".").lower()
        if not file_type:
            raise ValueError(f"cannot tell the mesh format of {str(path)!r}")
        fd, tmp = tempfile.mkstemp(
            prefix=f".{path.name}.", suffix=path.suffix, dir=path.parent or "."
        )
        os.close(fd)
        try:
            self.to_trimesh().export(tmp, file_type=file_type)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @staticmethod
    def concatenate(meshes) -> Mesh:
        """One mesh holding all faces of `meshes`."""
        meshes = [m for m in meshes if not m.is_empty]
        if not meshes:
            return Mesh.empty()
        offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
        return Mesh(
            np.concatenate([m.vertices for m in meshes]),
            np.concatenate([m.faces + o for m, o in zip(meshes, offsets, strict=True)]),
        )
