"""A model's appearance: its colour at every point of its surface.

What a camera sees of a model is its shape *and* the colour on it. A model
carries colour as per-vertex or per-face colours (PLY, OFF, GLB) or as a UV
texture (OBJ+MTL, BOP's PLY with ``comment TextureFile``, glTF). pimech
keeps either as **corner data** of the cleaned mesh — three colours, or
three texture coordinates, per face — so welding, dropping and reorienting
faces on load (:mod:`pimech.normalize`) moves the colour with its face, and
the colour of a surface point is a function of the face it lies on and its
barycentric coordinates.

Colours are compared as a camera's picture is: a texture is **filtered at
the scale of the samples** that compare it (a mip level per face, chosen
from the texels one sample spacing covers on that face), in linear light,
then converted to CIELAB (D65). The difference is CIE76's ΔE*ab with the
lightness difference halved (``ΔE = √((ΔL*/k_L)² + Δa*² + Δb*²)``, ``k_L = 2``: the
lightness weight of CMC's and CIE94's acceptability formulas, l:c = 2:1):
baked-in shading and exposure move lightness far more than chromaticity,
and a printed pattern differs in both.
"""

from __future__ import annotations

import hashlib
import io
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import GeometryError
from .thresholds import thresholds

#: Texture images of more pixels than this are refused before they are
#: decoded (64 Mpixel: a 8192² atlas; its RGB decode takes 192 MiB).
MAX_TEXTURE_PIXELS = 1 << 26
#: Textures of models of up to this many faces are covered by drawing each UV triangle (0.13 s for
#: 16k), larger ones by points (:meth:`Texture.covering`).
RASTER_FACES = 200_000
#: A decoded texture is reduced (by an integer box filter) to at most this
#: many pixels a side: 4000 decision samples over a model's surface cover
#: 17-45 texels each at 2048² (a UV atlas filling 30-100 % of it), so the
#: levels the decision reads are all coarser.
TEXTURE_SIDE = 2048

_SRGB_TO_XYZ = np.array([[0.4124564, 0.3575761, 0.1804375],
                         [0.2126729, 0.7151522, 0.0721750],
                         [0.0193339, 0.1191920, 0.9503041]])
_D65 = np.array([0.95047, 1.0, 1.08883])


def srgb_to_linear(srgb: NDArray[np.floating]) -> NDArray[np.float32]:
    """sRGB in [0, 1] to linear light (IEC 61966-2-1)."""
    c = np.clip(np.asarray(srgb, dtype=np.float32), 0.0, 1.0)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


#: :func:`srgb_to_linear` of every 8-bit value: a decoded texture is looked up, not raised to 2.4.
_LINEAR_OF_BYTE = srgb_to_linear(np.arange(256) / 255.0)


def linear_to_srgb8(rgb: NDArray[np.floating]) -> NDArray[np.uint8]:
    """Linear RGB to 8-bit sRGB (to draw a colour)."""
    c = np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0)
    srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


def linear_to_lab(rgb: NDArray[np.floating]) -> NDArray[np.float32]:
    """Linear sRGB ``(..., 3)`` to CIELAB ``(..., 3)`` (D65 white)."""
    xyz = (np.asarray(rgb, dtype=np.float64) @ _SRGB_TO_XYZ.T) / _D65
    eps = (6.0 / 29.0) ** 3
    f = np.where(xyz > eps, np.cbrt(np.maximum(xyz, eps)), xyz / (3 * (6.0 / 29.0) ** 2) + 4.0 / 29.0)
    lab = np.stack([116.0 * f[..., 1] - 16.0, 500.0 * (f[..., 0] - f[..., 1]), 200.0 * (f[..., 1] - f[..., 2])],
                   axis=-1)
    return lab.astype(np.float32)


def colour_difference(lab_a: NDArray[np.floating], lab_b: NDArray[np.floating], shading: float = 1.0
                      ) -> NDArray[np.float64]:
    """ΔE between CIELAB colours ``(..., 3)``, lightness weighted by ``1/k_L``
    (``thresholds.colour_lightness_weight``); with ``shading`` > 1, the least ΔE over ``lab_b`` lit
    by any factor up to ``shading`` brighter or darker.

    Lighting a surface by ``k`` (linear light) scales ``(L* + 16, a*, b*)`` by ``k^(1/3)`` (exactly,
    above CIELAB's dark threshold): the best factor within the range is one projection.
    """
    a = np.asarray(lab_a, dtype=np.float64) + np.array([16.0, 0.0, 0.0])
    b = np.asarray(lab_b, dtype=np.float64) + np.array([16.0, 0.0, 0.0])
    weight = np.array([1.0 / thresholds.colour_lightness_weight, 1.0, 1.0])
    if shading > 1.0:
        wa, wb = a * weight, b * weight
        best = np.einsum("...i,...i->...", wa, wb) / np.maximum(np.einsum("...i,...i->...", wb, wb), 1e-12)
        scale = np.clip(best, shading ** (-1.0 / 3.0), shading ** (1.0 / 3.0))
        b = b * scale[..., None]
    d = (a - b) * weight
    return np.sqrt(np.einsum("...i,...i->...", d, d))


@dataclass(frozen=True)
class Texture:
    """A texture image, and its mip pyramid in linear light over the texels its faces cover.

    A texture atlas leaves most of its image unused (half of a scanned
    model's, often black); a mip level averaged over those texels would bleed
    the background into every chart's border. So each level holds the
    coverage-weighted colour (colour × coverage, and coverage) of the texels
    the model's triangles cover (:meth:`covering`), and a sample divides one by
    the other.

    Attributes
    ----------
    pixels : (h, w, 3) uint8
        The (reduced, see :data:`TEXTURE_SIDE`) sRGB image, row 0 at the top (``v = 1``).
    name : str
        The file it came from, for messages.
    digest : bytes
        Of the decoded 8-bit pixels: what the object id hashes.
    covered : (h, w) bool or None
        The texels the faces cover (``None``: every texel).
    """

    pixels: NDArray[np.uint8] = field(repr=False)
    name: str
    digest: bytes
    covered: NDArray[np.bool_] | None = field(default=None, repr=False)

    @classmethod
    def from_pixels(cls, pixels: NDArray[np.uint8], name: str) -> Texture:
        """From ``(h, w, 3)`` 8-bit sRGB pixels."""
        digest = hashlib.blake2b(np.ascontiguousarray(pixels).tobytes()
                                 + repr(pixels.shape).encode(), digest_size=16).digest()
        return cls(np.ascontiguousarray(pixels), name, digest)

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` of level 0."""
        return self.pixels.shape[1], self.pixels.shape[0]

    def covering(self, corner_uv: NDArray[np.floating]) -> Texture:
        """The same image, its pyramid over the texels that the ``(m, 3, 2)`` UV triangles cover.

        Up to :data:`RASTER_FACES` triangles are drawn (Pillow's polygon fill, outline included:
        every texel a triangle touches); more are rasterised by points spread over each (one per
        two texels it covers, and its corners and edge midpoints, with a fixed seed). A texel inside
        a chart that no point hit only leaves its neighbours to stand for it: what matters is that
        no texel outside the charts takes part.
        """
        import PIL.Image
        import PIL.ImageDraw

        w, h = self.size
        uv = np.asarray(corner_uv, dtype=np.float64)
        px = np.stack([np.mod(uv[..., 0], 1.0) * w, (1.0 - np.mod(uv[..., 1], 1.0)) * h], axis=-1)
        if len(px) <= RASTER_FACES:
            image = PIL.Image.new("1", (w, h), 0)
            draw = PIL.ImageDraw.Draw(image)
            for triangle in px.tolist():
                draw.polygon([tuple(p) for p in triangle], fill=1, outline=1)
            return replace(self, covered=np.asarray(image, dtype=bool))
        e1, e2 = px[:, 1] - px[:, 0], px[:, 2] - px[:, 0]
        area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
        count = np.minimum(np.ceil(0.5 * area).astype(np.int64), w * h // max(len(area), 1) + 1)
        face = np.repeat(np.arange(len(area)), count)
        rng = np.random.default_rng(thresholds.sampling_seed)
        r1, r2 = np.sqrt(rng.random(face.size)), rng.random(face.size)
        inside = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
        bary = np.concatenate([inside, np.tile(_EDGE_POINTS, (len(area), 1))])
        face = np.concatenate([face, np.repeat(np.arange(len(area)), len(_EDGE_POINTS))])
        corners = px[face]
        points = bary[:, :1] * corners[:, 0] + bary[:, 1:2] * corners[:, 1] + bary[:, 2:] * corners[:, 2]
        covered = np.zeros((h, w), dtype=bool)
        rows, cols = points[:, 1].astype(np.int64), points[:, 0].astype(np.int64)
        covered[np.minimum(rows, h - 1), np.minimum(cols, w - 1)] = True
        return replace(self, covered=covered)

    @cached_property
    def levels(self) -> list[NDArray[np.float32]]:
        """``(h, w, 4)`` per level: the coverage-weighted linear RGB and the coverage; level 0 the image,
        each next one the sum of 2×2 texels over 4."""
        weight = np.ones(self.pixels.shape[:2], np.float32) if self.covered is None else self.covered.astype(np.float32)
        base = np.empty((*self.pixels.shape[:2], 4), dtype=np.float32)
        base[..., :3] = _LINEAR_OF_BYTE[self.pixels] * weight[..., None]
        base[..., 3] = weight
        levels = [base]
        while min(levels[-1].shape[:2]) > 1:
            top = levels[-1]
            h, w = top.shape[0] // 2, top.shape[1] // 2
            # Pairs of rows, then pairs of columns, each a contiguous sum (4x faster than 4 strided views).
            rows = top[: 2 * h].reshape(h, 2, top.shape[1], 4)
            pairs = (rows[:, 0] + rows[:, 1])[:, : 2 * w].reshape(h, w, 2, 4)
            levels.append((pairs[:, :, 0] + pairs[:, :, 1]) * np.float32(0.25))
        return levels

    def sample(self, uv: NDArray[np.float64], level: NDArray[np.int64]) -> NDArray[np.float32]:
        """Linear RGB at ``(n, 2)`` texture coordinates (wrapping), bilinear on each one's mip ``level``
        over the covered texels (the nearest texel's own colour where none is near)."""
        out = np.empty((uv.shape[0], 4), dtype=np.float32)
        top = len(self.levels) - 1
        level = np.clip(level, 0, top)
        for lv in np.unique(level):
            rows = np.flatnonzero(level == lv)
            out[rows] = _bilinear(self.levels[int(lv)], uv[rows])
        colour = (out[:, :3] / np.maximum(out[:, 3:], np.float32(1e-12))).astype(np.float32)
        bare = np.flatnonzero(out[:, 3] < 1e-4)
        if bare.size:
            h, w = self.pixels.shape[:2]
            x = np.floor(np.mod(uv[bare, 0], 1.0) * w).astype(np.int64) % w
            y = np.floor((1.0 - np.mod(uv[bare, 1], 1.0)) * h).astype(np.int64) % h
            colour[bare] = _LINEAR_OF_BYTE[self.pixels[y, x]]
        return colour


#: Barycentric points that rasterise a thin triangle: its corners and edge midpoints.
_EDGE_POINTS = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]], float)


def _bilinear(image: NDArray[np.float32], uv: NDArray[np.float64]) -> NDArray[np.float32]:
    """Bilinear samples of ``image`` ``(h, w, c)`` at ``(n, 2)`` wrapping texture coordinates (v up)."""
    h, w = image.shape[:2]
    x = np.mod(uv[:, 0], 1.0) * w - 0.5
    y = (1.0 - np.mod(uv[:, 1], 1.0)) * h - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    xa, ya = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    xb, yb = (xa + 1) % w, (ya + 1) % h
    return np.asarray(((1 - fy) * ((1 - fx) * image[ya, xa] + fx * image[ya, xb])
                       + fy * ((1 - fx) * image[yb, xa] + fx * image[yb, xb])), dtype=np.float32)


class UnreadableTexture(GeometryError):
    """A texture whose bytes are no image, or do not decode: the model keeps its geometry, and the
    readers record it as a problem (a warning, or an error under the appearance convention), as a
    missing file. A texture too large to decode is refused outright (:func:`check_texture_size`)."""


def decode_texture(data: bytes, name: str, where: str) -> Texture:
    """Decode a PNG, JPEG or WebP texture, refusing one over :data:`MAX_TEXTURE_PIXELS` before decoding it."""
    import PIL.Image

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PIL.Image.DecompressionBombWarning)  # refused below, by our limit
        try:
            image = PIL.Image.open(io.BytesIO(data))
        except PIL.Image.DecompressionBombError:
            raise GeometryError(where, f"texture {name!r} has more pixels than a texture may decode to") from None
        except Exception as exc:  # Pillow raises anything from OSError to SyntaxError on a bad header
            raise UnreadableTexture(where, f"texture {name!r} is not a readable image ({str(exc)[:80]})") from None
        return texture_of_image(image, name, where)


def texture_of_image(image: Any, name: str, where: str) -> Texture:
    """A texture from an opened (not yet decoded) Pillow image, bounded before it is decoded."""
    width, height = image.size
    check_texture_size(width, height, name, where)
    try:
        factor = max(1, -(-max(width, height) // TEXTURE_SIDE))
        if factor > 1 and image.mode in ("RGB", "L"):  # (with alpha, reducing first could round otherwise)
            image = image.reduce(factor)  # before the RGB copy: one full-size image held, not two
            factor = 1
        rgb = image.convert("RGB")
        if factor > 1:
            rgb = rgb.reduce(factor)
        pixels = np.asarray(rgb, dtype=np.uint8)
    except MemoryError:  # a memory ceiling, not a texture that does not decode
        raise
    except Exception as exc:
        raise UnreadableTexture(where, f"texture {name!r} does not decode ({str(exc)[:80]})") from None
    return Texture.from_pixels(pixels, name)


def texture_too_large(width: int, height: int, name: str) -> str | None:
    """Why a texture of this size is refused (its decoded size exceeds :data:`MAX_TEXTURE_PIXELS`), or ``None``."""
    if width * height <= MAX_TEXTURE_PIXELS:
        return None
    return (f"texture {name!r} is {width}×{height} pixels, more than the "
            f"{MAX_TEXTURE_PIXELS // (1 << 20)} Mpixel a texture may decode to")


def check_texture_size(width: int, height: int, name: str, where: str) -> None:
    """Refuse a texture whose decoded size exceeds :data:`MAX_TEXTURE_PIXELS`."""
    refused = texture_too_large(width, height, name)
    if refused is not None:
        raise GeometryError(where, refused)


@dataclass(frozen=True)
class Appearance:
    """Colour on a mesh, as corner data of its faces (module text).

    A point's colour is its face's corner colours interpolated, times its
    texture's colour at the interpolated texture coordinates where the face
    has a texture (glTF's ``COLOR_0 × baseColorTexture``, an MTL's
    ``Kd × map_Kd``).

    Attributes
    ----------
    kind : {"vertex_colors", "face_colors", "texture", "point_colors"}
        Where the colour came from (``"texture"`` if any face has one; ``"point_colors"``: a point
        cloud's, each point a primitive of one corner).
    corner_colours : (m, 3, 3) or, for a point cloud, (n, 1, 3) float32
        Linear RGB at each face's corners (white where only a texture colours it), or at each point.
    corner_uv : (m, 3, 2) float32 or None
        Texture coordinates at each face's corners.
    face_texture : (m,) int32 or None
        Each face's texture (an index into ``textures``), −1 for none.
    textures : tuple of Texture
    """

    kind: str
    corner_colours: NDArray[np.float32]
    corner_uv: NDArray[np.float32] | None = None
    face_texture: NDArray[np.int32] | None = None
    textures: tuple[Texture, ...] = field(default=(), repr=False)

    def take(self, faces: NDArray[np.int64], corners: NDArray[np.int64] | None = None) -> Appearance:
        """The appearance of a subset of faces (``faces`` indexes them), corners reordered by ``corners``."""
        def pick(a: NDArray[Any]) -> NDArray[Any]:
            out = a[faces]
            return out if corners is None else np.ascontiguousarray(out[:, corners])
        uv = None if self.corner_uv is None else pick(self.corner_uv)
        which = None if self.face_texture is None else self.face_texture[faces]
        return Appearance(self.kind, pick(self.corner_colours), uv, which, self.textures)

    @property
    def faces(self) -> int:
        return int(self.corner_colours.shape[0])

    def texel_density(self, areas: NDArray[np.float64]) -> NDArray[np.float64]:
        """Texels per model unit of length on each face (0 on a face without a texture)."""
        out = np.zeros(areas.shape[0])
        if self.corner_uv is None or self.face_texture is None:
            return out
        for k, texture in enumerate(self.textures):
            rows = np.flatnonzero(self.face_texture == k)
            uv = self.corner_uv[rows].astype(np.float64) * np.array(texture.size, dtype=np.float64)
            e1, e2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
            texel_area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
            out[rows] = np.sqrt(texel_area / np.maximum(areas[rows], 1e-300))
        return out

    def levels(self, areas: NDArray[np.float64], spacing: float) -> NDArray[np.int64]:
        """Per face, the mip level whose texels are ``spacing`` (model units) large there."""
        footprint = self.texel_density(areas) * spacing
        return np.floor(np.log2(np.maximum(footprint, 1.0))).astype(np.int64)

    def linear(self, faces: NDArray[np.int64], bary: NDArray[np.float64],
               level: NDArray[np.int64] | None = None) -> NDArray[np.float32]:
        """Linear RGB at points given by their ``faces`` ``(n,)`` and barycentric coordinates ``(n, 3)``;
        a texture is read on the mip ``level`` of each face (``(m,)``; level 0 without)."""
        out = np.einsum("nk,nkc->nc", bary, self.corner_colours[faces]).astype(np.float32)
        if self.corner_uv is None or self.face_texture is None:
            return out
        which = self.face_texture[faces]
        for k, texture in enumerate(self.textures):
            rows = np.flatnonzero(which == k)
            if rows.size == 0:
                continue
            f = faces[rows]
            uv = np.einsum("nk,nkc->nc", bary[rows], self.corner_uv[f].astype(np.float64))
            lv = np.zeros(rows.size, dtype=np.int64) if level is None else level[f]
            out[rows] *= texture.sample(uv, lv)
        return out

    def lab(self, faces: NDArray[np.int64], bary: NDArray[np.float64],
            level: NDArray[np.int64] | None = None) -> NDArray[np.float32]:
        """CIELAB at the given points (:meth:`linear`)."""
        return linear_to_lab(self.linear(faces, bary, level))

    def corner_key(self) -> NDArray[np.uint8]:
        """``(m, 3, k)`` bytes per corner that the object id hashes: the 8-bit colour, and where a
        texture is, the texture's index and the coordinates at single precision."""
        c = self.corner_colours
        key = linear_to_srgb8(c)
        if self.corner_uv is None or self.face_texture is None:
            return key
        uv = np.ascontiguousarray(self.corner_uv, dtype="<f4").view(np.uint8).reshape(c.shape[0], 3, 8)
        index = np.repeat(self.face_texture.astype("<i4").view(np.uint8).reshape(-1, 1, 4), 3, axis=1)
        return np.concatenate([key, index, uv], axis=2)

    def identity(self) -> bytes:
        """What, besides the corner data, tells this appearance apart: the textures' pixels."""
        return b"".join(t.digest for t in self.textures)


def concatenate(parts: list[Appearance]) -> Appearance:
    """The appearance of meshes joined in this order (their textures listed once each)."""
    if len(parts) == 1:
        return parts[0]
    textures: list[Texture] = []
    uv, index = [], []
    for part in parts:
        if part.corner_uv is None or part.face_texture is None:
            uv.append(np.zeros((part.faces, 3, 2), dtype=np.float32))
            index.append(np.full(part.faces, -1, dtype=np.int32))
            continue
        uv.append(part.corner_uv)
        index.append(np.where(part.face_texture >= 0, part.face_texture + len(textures), -1).astype(np.int32))
        textures.extend(part.textures)
    kinds = {p.kind for p in parts}
    kind = "texture" if "texture" in kinds else "vertex_colors" if "vertex_colors" in kinds else "face_colors"
    colours = np.concatenate([p.corner_colours for p in parts])
    if not textures:
        return Appearance(kind, colours)
    return Appearance(kind, colours, np.concatenate(uv), np.concatenate(index), tuple(textures))


def decision_spacing(areas: NDArray[np.float64]) -> float:
    """The spacing of the decision samples on a surface of these face areas: the scale colour is read at."""
    return float(np.sqrt(areas.sum() / thresholds.fine_samples))


def surface_colours(vertices: NDArray[np.float64], faces: NDArray[np.int64] | None,
                    areas: NDArray[np.float64] | None, appearance: Appearance
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float32]]:
    """Weighted colour points of a coloured model: ``(points (k, 3), weights (k,), CIELAB (k, 3))``.

    For a mesh, the edge midpoints of every face, a third of its area each
    (exact for a quadratic field over the triangle), coloured at the
    decision scale; for a point cloud (``faces`` and ``areas`` ``None``),
    its points with unit weights. They move rigidly with the model, so
    moments of the colour computed from them are equivariant
    (:class:`pimech.frame.FrameSelector`).
    """
    if faces is None or areas is None:
        return vertices, np.ones(vertices.shape[0]), linear_to_lab(appearance.corner_colours[:, 0])
    mid = np.array([[0.5, 0.5, 0.0], [0.0, 0.5, 0.5], [0.5, 0.0, 0.5]])
    m = faces.shape[0]
    face = np.repeat(np.arange(m), 3)
    bary = np.tile(mid, (m, 1))
    points = np.einsum("nk,nkc->nc", bary, vertices[faces[face]])
    lab = appearance.lab(face, bary, appearance.levels(areas, decision_spacing(areas)))
    return points, np.repeat(areas / 3.0, 3), lab


def from_vertex_colours(rgba: NDArray[np.integer], faces: NDArray[np.int64]) -> Appearance:
    """Per-vertex 8-bit colours ``(n, 3|4)`` as corner data of ``faces``."""
    linear = _LINEAR_OF_BYTE[np.clip(np.asarray(rgba)[:, :3], 0, 255).astype(np.uint8)]
    return Appearance("vertex_colors", np.ascontiguousarray(linear[faces]))


def from_point_colours(rgba: NDArray[np.integer]) -> Appearance:
    """A point cloud's 8-bit colours ``(n, 3|4)``: each point a primitive with one corner, so that its
    colour is read as a face's is (``faces`` the point indices, ``bary`` ones ``(k, 1)``)."""
    linear = _LINEAR_OF_BYTE[np.clip(np.asarray(rgba)[:, :3], 0, 255).astype(np.uint8)]
    return Appearance("point_colors", np.ascontiguousarray(linear[:, None, :]))


def point_colour_or_none(rgba: NDArray[np.integer] | None, count: int) -> Appearance | None:
    """:func:`from_point_colours` for ``count`` points, or ``None`` where there are none of that many,
    or all are one colour (a scanner's or an exporter's default carries no colour)."""
    if rgba is None or len(rgba) != count or count == 0:
        return None
    appearance = from_point_colours(rgba)
    return None if is_uniform(appearance) else appearance


def from_face_colours(rgba: NDArray[np.integer]) -> Appearance:
    """Per-face 8-bit colours ``(m, 3|4)``: the same colour at a face's three corners."""
    linear = _LINEAR_OF_BYTE[np.clip(np.asarray(rgba)[:, :3], 0, 255).astype(np.uint8)]
    return Appearance("face_colors", np.ascontiguousarray(np.repeat(linear[:, None], 3, axis=1)))


def from_uv(uv: NDArray[np.floating], faces: NDArray[np.int64], texture: Texture,
            colour: NDArray[np.floating] | None = None) -> Appearance:
    """Per-vertex texture coordinates ``(n, 2)`` of ``faces`` and their texture, times a linear ``colour``
    (``(n, 3)`` per vertex or ``(3,)``; white by default)."""
    m = faces.shape[0]
    tint = np.ones(3, dtype=np.float32) if colour is None else np.asarray(colour, dtype=np.float32)
    corners = tint[faces] if tint.ndim == 2 else np.broadcast_to(tint, (m, 3, 3))
    coordinates = np.asarray(uv, dtype=np.float32).reshape(len(uv), -1)
    if coordinates.shape[1] < 2:  # OBJ's "vt u": v is 0 where a file leaves it out
        coordinates = np.pad(coordinates, ((0, 0), (0, 2 - coordinates.shape[1])))
    corner_uv = np.ascontiguousarray(coordinates[:, :2][faces])
    return Appearance("texture", np.ascontiguousarray(corners, dtype=np.float32), corner_uv,
                      np.zeros(m, dtype=np.int32), (texture.covering(corner_uv),))


def white(count: int) -> Appearance:
    """``count`` faces that carry no colour of their own, among parts that do: white, glTF's default."""
    return Appearance("face_colors", np.ones((count, 3, 3), dtype=np.float32))


#: Texels within this many 8-bit steps of each other are one colour (a flat colour through JPEG).
UNIFORM_TEXEL_STEPS = 1


def is_uniform(appearance: Appearance) -> bool:
    """Does every point carry one colour? A model exported with a constant colour carries none, nor
    one whose textures show a single colour where its faces take them (a placeholder image)."""
    c = appearance.corner_colours.reshape(-1, 3)
    if not np.all(np.abs(c - c[0]) <= 1e-6):
        return False
    colours = [_single_colour(t) for t in appearance.textures]
    found = [k for k in colours if k is not None]
    return len(found) == len(colours) and all(np.array_equal(k, found[0]) for k in found)


def _single_colour(texture: Texture) -> NDArray[np.uint8] | None:
    """The one colour of the texels a texture's faces cover, or ``None`` if they show more than one."""
    covered = texture.covered
    # Faces too thin to cover a texel of a tiny image take its texels all the same.
    texels = (texture.pixels if covered is None or not covered.any() else texture.pixels[covered]).reshape(-1, 3)
    spread = texels.max(axis=0).astype(np.int64) - texels.min(axis=0)
    return texels[0] if bool(np.all(spread <= UNIFORM_TEXEL_STEPS)) else None
