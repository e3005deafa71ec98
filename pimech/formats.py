"""The model file formats: their names, what they hold and the media types an upload may declare.

Data only (standard library), so that a front end lists the formats without
loading a reader; :data:`pimech.io.LOADERS` joins each with the reader of its
family (``meshes``, ``gltf``, ``clouds``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ModelFormat:
    """One readable format.

    Attributes
    ----------
    name : str
        Lower-case suffix, e.g. ``"ply"``.
    description : str
    holds : str
        ``"mesh"``, ``"point cloud"`` or ``"mesh or point cloud"``.
    media_types : tuple of str
        Media types an HTTP upload may declare for it.
    """

    name: str
    description: str
    holds: str
    media_types: tuple[str, ...]


#: Every readable format, by lower-case file suffix: meshes, glTF, point clouds.
MODEL_FORMATS: dict[str, ModelFormat] = {f.name: f for f in (
    ModelFormat("ply", "Stanford PLY, ascii or binary (mesh, or points without faces)", "mesh or point cloud",
                ("model/ply", "application/ply")),
    ModelFormat("obj", "Wavefront OBJ (materials skipped)", "mesh or point cloud", ("model/obj",)),
    ModelFormat("stl", "STL, ascii or binary (welded on load)", "mesh",
                ("model/stl", "model/x.stl-binary", "model/x.stl-ascii")),
    ModelFormat("off", "Object File Format", "mesh or point cloud", ("model/x-off",)),
    ModelFormat("glb", "binary glTF 2.0 (scenes flattened)", "mesh or point cloud", ("model/gltf-binary",)),
    ModelFormat("gltf", "glTF 2.0 JSON with embedded buffers", "mesh or point cloud", ("model/gltf+json",)),
    ModelFormat("pcd", "Point Cloud Data (ascii or binary)", "point cloud", ()),
    ModelFormat("xyz", "text, one 'x y z' point per line", "point cloud", ()),
    ModelFormat("npy", "NumPy array of shape (n, 3)", "point cloud", ("application/x-npy",)),
)}
FORMATS: tuple[str, ...] = tuple(MODEL_FORMATS)
MESH_FORMATS: tuple[str, ...] = tuple(k for k, v in MODEL_FORMATS.items() if "mesh" in v.holds)
#: Media type -> format, for uploads that declare one.
MEDIA_TYPES: dict[str, str] = {m: k for k, v in MODEL_FORMATS.items() for m in v.media_types}
