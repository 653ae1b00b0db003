"""The proxy lets through every ray that hits the reconstruction it stands
for (tests mirror reshadow/shadows/ray/_proxy.py)."""

import numpy as np
import pytest

from reshadow.camera import Camera
from reshadow.shadows.ray._heightfield import build
from reshadow.shadows.ray._proxy import ProxyScene
from reshadow.surface import reconstruct


def _ortho(w, h):
    w2n = np.zeros((4, 4))
    w2n[0, 0], w2n[1, 1], w2n[3, 0], w2n[3, 1], w2n[3, 3] = 0.1, -0.1, 0.5, 0.5, 1
    w2n[2, 2] = 1
    return Camera(np.eye(4), w2n, w, h)


def _scene(kind, h=24, w=32):
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=w, height=h)
    yy, xx = np.mgrid[0:h, 0:w]
    if kind == "orthographic ball":
        # A sphere cap over nothing, seen along the z axis: its mirrored back
        # lies where f (= -z under the contract's y-down NDC) is smallest
        r2 = (xx - w / 2) ** 2 + (yy - h / 2) ** 2
        rr = (h / 3) ** 2
        z = np.where(r2 < rr, 4.0 - 0.1 * np.sqrt(np.maximum(rr - r2, 0)), np.inf)
        return _ortho(w, h), z
    if kind == "orthographic":
        # A bumpy surface with a block standing out, seen along the z axis
        z = 5.0 + np.sin(xx / 3.0) * np.cos(yy / 2.5)
        z[8:14, 10:18] = 2.0
        return _ortho(w, h), z
    if kind == "ball":
        # A sphere's front over a far wall: a back completion and a jump
        r2 = (xx - w / 2) ** 2 + (yy - h / 2) ** 2
        z = np.where(r2 < (h / 3) ** 2, 4.0 - np.sqrt(np.maximum(
            (h / 3) ** 2 - r2, 0)) / (h / 3), 9.0)  # fmt: skip
    elif kind == "slope":
        # A plane seen at a grazing angle, holes in it
        z = 2.0 + 0.4 * yy + 0.01 * xx
        z[(xx * 7 + yy * 3) % 11 == 0] = np.inf
    else:
        rng = np.random.default_rng(1)
        z = rng.uniform(3.0, 8.0, (h, w))
        z[rng.random((h, w)) < 0.3] = np.inf
    return cam, z


def _rays(cam, z, n, seed):
    rng = np.random.default_rng(seed)
    pts = cam.points(z)[np.isfinite(z)]
    lo, hi = pts.min(0) - 2.0, pts.max(0) + 2.0
    o = rng.uniform(lo, hi, (n, 3))
    # Some rays start on the surface itself, as shadow rays do
    k = n // 2
    o[:k] = pts[rng.integers(0, len(pts), k)] + rng.normal(0, 0.01, (k, 3))
    o[:, 2] = np.maximum(o[:, 2], 0.5)  # in front of the camera
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = rng.uniform(0.5, 20.0, n)
    return o, d, t


@pytest.mark.parametrize(
    "kind", ["ball", "slope", "random", "orthographic", "orthographic ball"]
)
@pytest.mark.parametrize("back", ["none", "auto", "mirror"])
def test_every_hit_passes_the_proxy(kind, back):
    cam, z = _scene(kind)
    mesh = reconstruct(z, cam, back=back)
    zs = cam.points(z)[..., 2][np.isfinite(z)]
    zdeep = None if back == "none" else 4 * zs.max() - 3 * zs.min()
    proxy = ProxyScene(z, cam, zdeep=zdeep)
    origin = proxy.origin
    scene = build(mesh.vertices - origin, mesh.faces, camera=cam, origin=origin)
    o, d, t = _rays(cam, z, 20000, 7)
    hit = scene.occluded(o - origin, d, t)
    may = proxy.maybe(o - origin, d, t)
    assert hit.any()
    assert not (hit & ~may).any(), int((hit & ~may).sum())
    # and the proxy is a test, not "always": many misses are told apart
    assert (~may).sum() > 0.2 * (~hit).sum()
    # the proxy's box holds the mesh
    lo, hi = proxy.bounds
    assert (mesh.vertices >= lo).all() and (mesh.vertices <= hi).all()


def test_an_empty_image_has_an_empty_proxy():
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=4, height=3)
    z = np.full((3, 4), np.inf)
    proxy = ProxyScene(z, cam)
    assert proxy.is_empty and proxy.bounds is None
    assert not proxy.maybe(np.zeros((2, 3)), np.ones((2, 3)), 1.0).any()


def test_a_ray_behind_a_wall_without_back_cannot_hit_it():
    # A wall at z = 5 seen head-on: rays running behind it, parallel to it,
    # cannot meet it without a back; with a back they may
    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=16, height=12)
    z = np.full((12, 16), 5.0)
    o = np.array([[-3.0, 0.0, 6.0]])
    d = np.array([[1.0, 0.0, 0.0]])
    flat = ProxyScene(z, cam, origin=np.zeros(3))
    assert not flat.maybe(o, d, 6.0).any()
    deep = ProxyScene(z, cam, zdeep=8.0,
                      origin=np.zeros(3))  # fmt: skip
    assert deep.maybe(o, d, 6.0).all()


@pytest.mark.parametrize("kind", ["ball", "slope"])
def test_any_maybe_is_whether_some_ray_may(kind):
    cam, z = _scene(kind)
    proxy = ProxyScene(z, cam, zdeep=None)
    o, d, t = _rays(cam, z, 3000, 11)
    may = proxy.maybe(o - proxy.origin, d, t)
    assert may.any() and not may.all()
    assert proxy.any_maybe(o - proxy.origin, d, t)
    assert not proxy.any_maybe(o[~may] - proxy.origin, d[~may], t[~may])
    # a single ray that may, among many that cannot
    k = np.flatnonzero(may)[0]
    pick = np.r_[np.flatnonzero(~may), k]
    assert proxy.any_maybe(o[pick] - proxy.origin, d[pick], t[pick])


def test_extreme_depths_keep_the_proxy_finite_and_conservative():
    # float32's largest depths, whose back limit passes float32: the proxy
    # stays finite and rays through the object still may hit
    from reshadow.surface import back_limit

    cam = Camera.look_at((0, 0, 0), (0, 0, 1), fov=50, width=16, height=12)
    z = np.full((12, 16), np.inf, np.float32)
    z[4:8, 4:10] = 3e38
    z[5, 5] = 1.0
    pts = cam.points(z.astype(np.float64))
    zs = pts[..., 2][np.isfinite(z)]
    zdeep = back_limit(float(zs.min()), float(zs.max()))
    proxy = ProxyScene(z, cam, zdeep=zdeep, origin=np.zeros(3))
    assert np.isfinite(proxy.bounds).all()
    d = cam.ndc_rays(np.array([[5.5 / 16, 5.5 / 12]]))[1]
    assert proxy.maybe(np.zeros((1, 3)), d, 2.0).all()
