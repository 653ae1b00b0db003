"""Stage 1 of the shadow engine: the casters' region labels by ``segment``."""

from __future__ import annotations

import numpy as np
import pytest

from reshadow.errors import CryptomatteError
from reshadow.shadows.geometry import caster_labels
from reshadow.shadows.settings import resolve
from segmentation import cryptomatte_labels, segment_depth

pytest.importorskip("embreex")

#: Two spheres in one caster layer, the near one in front of the far one (a
#: depth jump between them), over a plane layer lit from the side.
SCENE = {
    "ambient": 0.2,
    "camera": {"eye": [0.0, 3.0, 9.0], "target": [0.0, 1.0, 0.0], "fov": 45,
               "width": 64, "height": 48},
    "lights": [{"type": "point", "position": [-6.0, 6.0, 1.0], "intensity": 0.8}],
    "objects": [
        {"name": "near", "type": "sphere", "center": [-0.5, 1.1, 2.0],
         "radius": 0.7, "color": [0.8, 0.3, 0.2], "layer": "caster"},
        {"name": "far", "type": "sphere", "center": [0.6, 1.6, -2.0],
         "radius": 1.2, "color": [0.3, 0.4, 0.8], "layer": "caster"},
        {"name": "plane", "type": "plane", "point": [0, 0, 0], "normal": [0, 1, 0],
         "size": [12.0, 12.0], "color": [0.8, 0.8, 0.8], "layer": "plane"},
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def layers():
    from reshadow.testing.render import render

    kw = dict(width=64, height=48, supersample=2, cryptomatte=True)
    return render(SCENE, layers="caster", **kw), render(SCENE, layers="plane", **kw)


def test_segment_ids_gives_the_cryptomatte_objects(layers):
    caster, _ = layers
    got = caster_labels(caster, resolve(segment="ids"))
    ids = cryptomatte_labels(caster)
    assert ids.names == {1: "near", 2: "far"}
    assert np.array_equal(got, ids.labels)
    # 'both' splits them where depth does: never joins the two objects
    both = caster_labels(caster, resolve(segment="both"))
    for k in np.unique(both[both > 0]):
        assert len(np.unique(ids.labels[both == k])) == 1
    # 'depth' is the Canny segmentation, 'none' no labels
    depth = caster_labels(caster, resolve(segment="depth"))
    assert np.array_equal(depth, segment_depth(caster.z))
    assert caster_labels(caster, resolve(segment="none")) is None
    assert caster_labels(caster, resolve(segment=False)) is None
    # auto: 'both' where the image has Cryptomatte, 'depth' where not
    assert np.array_equal(caster_labels(caster, resolve()), both)
    plain = caster.copy()
    plain.attributes = []
    assert np.array_equal(caster_labels(plain, resolve()), depth)
    with pytest.raises(CryptomatteError, match="no Cryptomatte layers"):
        caster_labels(plain, resolve(segment="ids"))


def test_reshadow_with_segment_ids_uses_the_ids(layers):
    from reshadow.shadows import reshadow_pair

    caster, plane = layers
    ids = cryptomatte_labels(caster).labels
    got = reshadow_pair(caster, plane, segment="ids")
    want = reshadow_pair(caster, plane, labels_a=ids, segment="ids")
    assert np.array_equal(got[1].rgba, want[1].rgba)
    # and the labels matter: one surface over the jump shadows differently
    joined = reshadow_pair(caster, plane, segment="none")
    assert not np.array_equal(got[1].channels["shadow"], joined[1].channels["shadow"])


@pytest.mark.parametrize("quality", ["draft", "default"])
def test_deferred_casters_shadow_as_built_ones(layers, monkeypatch, quality):
    # A caster is built when a shadow ray may meet it (every caster here is
    # big enough to defer once the threshold is 0); the shadows are those of
    # casters built up front
    from reshadow import _constants
    from reshadow._instrument import counting
    from reshadow.shadows import reshadow_pair

    caster, plane = layers
    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 10**9)
    a0, b0 = reshadow_pair(caster, plane, quality=quality)
    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 0)
    with counting() as work:
        a1, b1 = reshadow_pair(caster, plane, quality=quality)
    assert work["deferred_caster_rays"] > 0
    _assert_same_shadows((a0, b0), (a1, b1))


def _assert_same_shadows(built, deferred):
    # Only the local frame's origin differs (the proxy's box centre, not
    # the mesh's): rays through edges may round to the other side
    for x, y in zip(built, deferred, strict=True):
        differ = np.abs(x.rgba - y.rgba).max(-1) > 1e-6
        assert differ.mean() <= 0.002, differ.sum()


@pytest.mark.parametrize("engine", ["heightfield", "auto"])
def test_a_caster_no_ray_reaches_is_never_segmented(layers, monkeypatch, engine):
    # The plane under the spheres casts no shadow on them: deferred behind
    # its proxy, it is never built, and its image never segmented; the
    # spheres, which the plane's shadow rays reach, are (their labels split
    # the two spheres). As a plane caster (engine 'auto') its labels are
    # made up front, to know its back is its plane (one region, in a pass),
    # and no part of its surface is built
    from reshadow import _constants
    from reshadow.image import DepthImage
    from reshadow.shadows import casters, reshadow_pair
    from reshadow.shadows.caster import ShadowCaster

    caster, plane = layers
    # Without its Cryptomatte: 'auto' segments it by depth alone, which
    # cannot fail (labels that may fail are made up front)
    plane = DepthImage(plane.rgba, plane.z, plane.camera, plane.lights)
    segmented = []
    real = casters.caster_labels

    def spy(image, *args, **kwargs):
        segmented.append(image is caster)
        return real(image, *args, **kwargs)

    monkeypatch.setattr(casters, "caster_labels", spy)
    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 0)
    built = []
    build = ShadowCaster._build

    def spy_build(self, mesh):
        built.append(1)
        return build(self, mesh)

    monkeypatch.setattr(ShadowCaster, "_build", spy_build)
    a1, b1 = reshadow_pair(caster, plane, engine=engine)
    assert sorted(segmented) == ([True] if engine == "heightfield" else [False, True])
    assert built == [1]  # the spheres' mesh only
    # The same shadows as with both segmented up front (nothing deferred)
    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 10**9)
    segmented.clear()
    a0, b0 = reshadow_pair(caster, plane, engine=engine)
    assert sorted(segmented) == [False, True]
    _assert_same_shadows((a0, b0), (a1, b1))


def test_segment_ids_without_cryptomatte_fails_up_front(layers, monkeypatch):
    # Labels that may fail are made up front, not when a deferred mesh is
    # built: segment='ids' on spheres without Cryptomatte (a depth jump
    # between them) is reported though no ray reaches them (a light under
    # the plane, no backs: the plane's rays go down, away from the spheres)
    from reshadow import _constants
    from reshadow.image import DepthImage
    from reshadow.shadows import reshadow_pair
    from reshadow.shadows.lights import Light

    caster, plane = layers
    bare = DepthImage(caster.rgba, caster.z, caster.camera, caster.lights)
    light = Light("point", position=(0.0, -5.0, 0.0))  # world space
    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 0)
    with pytest.raises(CryptomatteError):
        reshadow_pair(bare, plane, segment="ids", lights=[light], back="none")


# --------------------------------------------------------------------------
# a caster that is one plane


def _plane_caster(plane, monkeypatch, **knobs):
    from reshadow import _constants
    from reshadow.shadows.geometry import build_caster

    monkeypatch.setattr(_constants, "DEFER_MIN_PIXELS", 0)
    return build_caster(plane, resolve(**knobs))


def test_a_plane_layer_is_cast_as_its_plane(layers, monkeypatch):
    _, plane = layers
    caster = _plane_caster(plane, monkeypatch)
    assert caster.obj.backend == "plane" and caster.reach is not None
    # Its box is its mesh's (every vertex a point or a mean of points)
    mesh = caster.obj.mesh
    np.testing.assert_allclose(caster.obj.bounds, mesh.bounds, rtol=0, atol=1e-12)
    along = mesh.vertices @ caster.reach.normal
    assert (
        caster.reach.low - 1e-9
        <= along.min()
        <= along.max()
        <= caster.reach.high + 1e-9
    )
    # Not a plane: the spheres; a back that is not the plane's own
    spheres, _ = layers
    assert _plane_caster(spheres, monkeypatch).obj.backend != "plane"
    assert _plane_caster(plane, monkeypatch, back="mirror").obj.backend != "plane"


def test_a_plane_with_an_island_too_small_for_a_facet_is_its_mesh(layers, monkeypatch):
    # A patch of the plane seen alone (through a gap) with too few interior
    # pixels for a facet's normal is mirrored by 'auto' and 'slab': a back
    # off the plane, so the caster is its mesh; with no back it is the plane
    from reshadow.image import DepthImage

    _, plane = layers
    z = np.array(plane.z, np.float32)
    r, c = 40, 32  # on the plane, away from the frame's edge
    assert np.isfinite(z[r - 3 : r + 4, c - 3 : c + 4]).all()
    z[r - 3 : r + 4, c - 3 : c + 4] = np.nan
    z[r, c] = plane.z[r, c]  # one pixel alone in the gap
    island = DepthImage(plane.rgba, z, plane.camera, plane.lights)
    for back in ("auto", "slab"):
        assert _plane_caster(island, monkeypatch, back=back).obj.backend != "plane"
    assert _plane_caster(island, monkeypatch, back="none").obj.backend == "plane"


@pytest.mark.parametrize("back", ["auto", "none"])
def test_a_plane_in_regions_shadows_as_its_mesh(layers, monkeypatch, back):
    # Two labelled regions: no triangle joins them, so the plane has a seam
    # (the outline's fans round it); with a back each region gets its
    # facet's slab, no thicker than the plane. The spheres are lit from
    # under the plane, by a point and a sphere light
    from reshadow.shadows.engine import blocked_fractions
    from reshadow.shadows.geometry import build_caster
    from reshadow.shadows.lights import Light

    spheres, plane = layers
    lab = np.where(np.isfinite(plane.z), 1, 0).astype(np.int32)
    lab[:, 30:] *= 2
    w2c = spheres.camera.world_to_camera
    lights = [
        Light("point", position=(1.0, -3.0, 1.0)).transformed(w2c),
        Light("sphere", position=(7.5, -0.5, 0.0), radius=1.0).transformed(w2c),
    ]
    got = {}
    for engine in ("auto", "heightfield"):
        s = resolve(back=back, engine=engine)
        caster = _plane_caster(plane, monkeypatch, back=back, engine=engine)
        assert (caster.obj.backend == "plane") == (engine == "auto")
        caster = build_caster(plane, s, labels=lab)
        got[engine] = blocked_fractions(spheres, caster, lights, s)
    a, b = got["auto"], got["heightfield"]
    seen = np.isfinite(b)
    assert 0.05 < (b[seen] > 0).mean() < 0.95  # some shadow, not all
    assert np.array_equal(np.isfinite(a), seen)
    assert (np.abs(a - b)[seen] > 1e-6).mean() <= 0.002


def test_a_plane_casters_outline_is_the_mesh_of_its_pixels(layers, monkeypatch):
    # The outline's fans are reconstructed from the points of the kept
    # pixels only: the same mesh as from every pixel's points
    from reshadow.shadows.geometry import geometry_depth
    from reshadow.surface import reconstruct

    _, plane = layers
    scene = _plane_caster(plane, monkeypatch).obj._scene
    z = geometry_depth(plane)
    keep = np.zeros(z.shape, bool)
    keep[20:30] = True  # a band across the plane and a strip down it
    keep[:, 40:44] = True
    keep[24:26, 10:14] = False
    keep &= np.isfinite(z)
    got = scene._mesh(None, keep)
    want = reconstruct(z, plane.camera, mask=keep, back="none")
    assert len(want.faces) > 0
    assert np.array_equal(got.vertices, want.vertices)
    assert np.array_equal(got.faces, want.faces)
