"""The ICT FaceKit face model (../shared/facekit, see its manifest.json) and mesh composition.

A face of identity coefficients c and blendshape weights w, on the first V vertices:
    mesh = neutral + sum_k c_k identities[k] + sum_j w_j expressions[j]     (millimetres)

Topology fingerprint (what meta.json carries and what the C++ runtime recomputes):
  * triangles: every `f` line of neutral.obj, in file order, with 1-based indices made
    0-based (for `a/b/c` tokens only `a` counts); a polygon (v0, v1, ..., vn-1) is split as a
    fan into (v0, vi, vi+1) for i = 1 .. n-2; a polygon is kept only if all its vertices are
    < V. For the narrow face (V = 6706) that gives 6560 quads -> 13120 triangles.
  * sha256: hex SHA-256 of the triangle array as uint32 little-endian, row-major F x 3
    (v0 v1 v2 of triangle 0, then triangle 1, ...), i.e. 12*F bytes.
  * fingerprint = {"vertex_count": V, "triangle_count": F, "triangles_sha256": "..."}.
No geometry is ever written into the repository or a model file.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
import torch

REPO_ROOT = Path(__file__).resolve().parent.parent
NARROW_VERTICES = 6706


def default_facekit_path() -> Path:
    """MT_FACEKIT if set, else the repository's ../shared/facekit."""
    env = os.environ.get("MT_FACEKIT")
    if env:
        return Path(env)
    return (REPO_ROOT.parent / "shared" / "facekit").resolve()


def resolve_facekit(path: Optional[str]) -> Path:
    return Path(path) if path else default_facekit_path()


def read_obj(path: Path):
    verts: List[List[float]] = []
    polys: List[List[int]] = []
    with open(path, "r") as f:
        for line in f:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                polys.append(idx)
    return np.asarray(verts, dtype=np.float32), polys


def triangulate(polys: List[List[int]], vertex_count: int) -> np.ndarray:
    """Fan split in file order, polygons with any vertex >= V dropped. [F, 3] uint32."""
    tris = []
    for p in polys:
        if max(p) >= vertex_count or min(p) < 0:
            continue
        for i in range(1, len(p) - 1):
            tris.append((p[0], p[i], p[i + 1]))
    return np.asarray(tris, dtype=np.uint32).reshape(-1, 3)


def topology_fingerprint(triangles: np.ndarray, vertex_count: int) -> Dict:
    data = np.ascontiguousarray(triangles, dtype="<u4").tobytes()
    return {"vertex_count": int(vertex_count), "triangle_count": int(triangles.shape[0]),
            "triangles_sha256": hashlib.sha256(data).hexdigest()}


class FaceModel:
    """The face model restricted to its first V vertices (float32 torch tensors, mm)."""

    def __init__(self, path: Optional[str] = None, vertex_count: int = NARROW_VERTICES):
        self.path = resolve_facekit(path)
        manifest_path = self.path / "manifest.json"
        if not manifest_path.is_file():
            raise FileNotFoundError(
                f"{manifest_path}: face model not found (pass --facekit DIR or set MT_FACEKIT)")
        with open(manifest_path) as f:
            self.manifest = json.load(f)
        total = int(self.manifest["vertices"])
        if not 0 < vertex_count <= total:
            raise ValueError(f"{manifest_path}: vertex_count {vertex_count} not in 1..{total}")
        self.vertex_count = vertex_count
        neutral, polys = read_obj(self.path / self.manifest.get("neutral", "neutral.obj").split()[0])
        if neutral.shape[0] != total:
            raise ValueError(f"{self.path / 'neutral.obj'}: {neutral.shape[0]} vertices, "
                             f"manifest says {total}")
        self.neutral = torch.from_numpy(neutral[:vertex_count].copy())
        self.identities = self._read_modes("identities", total)
        self.expressions = self._read_modes("expressions", total)
        names_file = self.path / "expressions.txt"
        self.expression_names = names_file.read_text().split() if names_file.is_file() else []
        self.triangles = triangulate(polys, vertex_count)
        self.fingerprint = topology_fingerprint(self.triangles, vertex_count)
        self.landmarks = [int(i) for i in self.manifest["landmarks68"]["indices"]]

    def _read_modes(self, key: str, total: int) -> torch.Tensor:
        spec = self.manifest[key]
        shape = [int(s) for s in spec["shape"]]
        fpath = self.path / spec["file"]
        if shape[1:] != [total, 3]:
            raise ValueError(f"{fpath}: manifest shape {shape} does not match {total} vertices")
        expected = int(np.prod(shape)) * 4
        size = fpath.stat().st_size if fpath.is_file() else -1
        if size != expected:
            raise ValueError(f"{fpath}: {size} bytes, expected {expected} for shape {shape}")
        arr = np.fromfile(fpath, dtype="<f4").reshape(shape)[:, : self.vertex_count]
        # [K, V*3] for fast composition.
        return torch.from_numpy(np.ascontiguousarray(arr).reshape(shape[0], -1))

    def identity_face(self, coeffs) -> torch.Tensor:
        """[V, 3]: neutral + sum_k c_k I_k (the person's neutral template)."""
        c = torch.as_tensor(np.asarray(coeffs, dtype=np.float32))
        k = c.shape[0]
        return self.neutral + (c @ self.identities[:k]).view(-1, 3)

    def compose(self, identity_face: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """weights [..., 53] -> meshes [..., V, 3]."""
        w = torch.as_tensor(weights, dtype=torch.float32)
        off = (w.reshape(-1, w.shape[-1]) @ self.expressions[: w.shape[-1]])
        return identity_face + off.view(*w.shape[:-1], self.vertex_count, 3)
