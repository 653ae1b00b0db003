"""Each light's share of a receiver pixel's light, from the contract's radiometry.

Where the lights give their intensities (``../shared/CONTRACT.md``,
"Lights"), a receiver pixel p's light from light l is its irradiance there,
``E_l(p)`` (:func:`reshadow.shadows.radiometry.irradiance`, per colour
channel: the light's falloff, both cosines, its colour), a dome's
``pi I V_own(p)`` with ``V_own`` the sky the receiver saw
(:mod:`reshadow.shadows.dome`). Light l's share is
``share_l = E_l / sum_k E_k`` (per channel; 0 where the sum is 0), and a
full shadow from l removes it: ``c' = c (1 - sum_l share_l blocked_l)``
(:func:`reshadow.shadows.apply.apply_shadow` with strength 1). This holds
for a diffuse receiver lit by these lights alone (no ambient, no bounce).
"""

from __future__ import annotations

import numpy as np

__all__ = ["darkened_groups", "group_shares", "radiometric_shares", "receiver_frame"]


def receiver_frame(receiver, at=None, *, points=None,
                   depth=None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The points and normals a receiver's shadow rays start from.

    Parameters
    ----------
    receiver : DepthImage
        With a camera.
    at : tuple of ndarray, optional
        ``(rows, cols)`` of the pixels wanted; None: every pixel.
    points : callable, optional
        Without `at`: returns the receiver's camera points of its geometry
        depth where they are made already (only read); None: made here.
    depth : ndarray of float64, shape (M, N), optional
        With `at`: the receiver's geometry depth, C-ordered, where the
        caller keeps it for several calls; None: made here.

    Returns
    -------
    points, normals : ndarray of float64, shape (M, N, 3), or (K, 3) at `at`
        Camera space, from the receiver's geometry depth (de-terraced when
        quantized: :func:`reshadow.shadows.geometry.geometry_depth`);
        normals by :func:`reshadow.shadows.caster.grid_normals` (towards the
        camera). NaN where the receiver has no depth.
    """
    from .caster import grid_normals
    from .geometry import geometry_depth

    cam = receiver.require_camera("computing positions")
    if at is None:
        pts = cam.points(geometry_depth(receiver)) if points is None else points()
        return pts, grid_normals(pts)
    from .caster import depth_normals_at

    # The full grid's points and normals at the pixels asked for only: each
    # normal from its pixel's edge neighbours, as grid_normals takes it, and
    # its point in the same pass
    z = np.ascontiguousarray(geometry_depth(receiver) if depth is None else depth,
                             np.float64)  # fmt: skip
    if z.shape != cam.shape:
        raise ValueError(f"`depth` has shape {z.shape}, expected {cam.shape}")
    rows, cols = (np.ascontiguousarray(a, np.intp) for a in at)
    pts = np.empty((rows.size, 3))
    nrm, _ = depth_normals_at(z, cam, rows, cols, own=pts)
    return pts, nrm


def radiometric_shares(lights, points, normals, *, samples: int, sky=None, own=None):
    """Each light's share of each pixel's irradiance, per colour channel.

    Parameters
    ----------
    lights : sequence of Light
        Camera space, as `points`.
    points, normals : ndarray of shape (M, N, 3) or (K, 3)
        From :func:`receiver_frame` (the pixels of an image or some of them).
    samples : int
        Sample points of area lights (the ``samples`` knob: the shadow
        rays' own).
    sky : ndarray of shape (M, N) or (K,), optional
        ``V_own`` of :func:`reshadow.shadows.dome.dome_occlusion` for the
        dome lights; None: 1.
    own : ndarray of shape (L, M, N) or (L, K), optional
        The receiver's blocked fractions by its own reconstruction
        (``double='selfmap'``): the light the receiver did not get when it
        was rendered is left out of the sums.

    Returns
    -------
    share : ndarray of float64, shape (L, M, N, 3) or (L, K, 3)
        0 .. 1, summing to 1 over the lights where any light reaches the
        pixel, else 0 (and 0 where the receiver has no depth).
    """
    import _reshadow_native as _native

    from .._parallel import over_chunks
    from .radiometry import irradiance

    pts = np.asarray(points, np.float64)
    shape = pts.shape[:-1]
    flat = pts.reshape(-1, 3)
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    vis = None if sky is None else np.asarray(sky, np.float64).reshape(-1)
    if own is not None:
        own = np.asarray(own, np.float64).reshape(len(own), len(flat))
    lights = list(lights)
    e = np.zeros((len(lights), len(flat), 3))

    def part(lo, hi):
        # Every pixel's shares from its own point and normal alone: the
        # pixels in chunks, side by side
        ei = e[:, lo:hi]
        for i, light in enumerate(lights):
            if light.type == "dome":
                ei[i] = irradiance(light, flat[lo:hi], nrm[lo:hi],
                                   dome_visibility=None if vis is None
                                   else vis[lo:hi])  # fmt: skip
            else:
                ei[i] = irradiance(light, flat[lo:hi], nrm[lo:hi], samples=samples)
                if own is not None:
                    kept = 1.0 - np.nan_to_num(own[i, lo:hi], nan=0.0)
                    ei[i] *= np.clip(kept, 0.0, 1.0).reshape(-1, 1)
        # NaN where there is no depth (or no sky known): no light counted;
        # then each share of the sum, 0 where nothing lights the pixel (one
        # compiled pass, in place)
        _native.normalize_shares(e, lo, hi)

    over_chunks(len(flat), part)
    return e.reshape(len(lights), *shape, 3)


def group_shares(receiver, lights, groups, at=None) -> np.ndarray:
    """Each light's share of each pixel's colour from the receiver's light
    groups (name -> its R, G, B channel names), (L, M, N, 3) float64 in 0 .. 1:
    the group's colour over the beauty; a group that holds several lights
    gives each its part of their power. (L, K, 3) at the K pixels of `at`
    ((M, N) bool, in ``np.nonzero(at)`` order) only where it is given."""
    pick = (lambda a: a) if at is None else (lambda a: np.asarray(a)[at])
    colour = pick(receiver.rgba[..., :3]).astype(np.float64)
    share = np.zeros((len(lights), *colour.shape))
    for i, light in enumerate(lights):
        group = np.stack([pick(receiver.channels[c]) for c in groups[light.name]], -1)
        members = [x for x in lights if x.name == light.name]
        power = sum(x.power for x in members)
        part = light.power / power if power > 0 else 1.0 / len(members)
        with np.errstate(invalid="ignore", divide="ignore"):
            share[i] = np.where(colour > 0, part * group / colour, 0.0)
    return np.clip(np.nan_to_num(share), 0.0, 1.0)


def darkened_groups(receiver, rgba, maps, lights, groups) -> dict:
    """The receiver's light-group channels with the beauty's loss taken from
    the groups whose light is blocked (in proportion to what each loses)."""
    lost = receiver.rgba[..., :3].astype(np.float64) - rgba[..., :3]
    black = np.where(np.isfinite(maps), 1.0 - np.clip(maps, 0.0, 1.0), 0.0)
    names = list(dict.fromkeys(light.name for light in lights))
    blocked = {}
    for name in names:
        group = np.stack([receiver.channels[c] for c in groups[name]], -1)
        members = [i for i, light in enumerate(lights) if light.name == name]
        powers = np.array([lights[i].power for i in members], np.float64)
        wts = (
            powers / powers.sum()
            if powers.sum() > 0
            else np.full(len(members), 1.0 / len(members))
        )
        frac = np.tensordot(wts, black[members], axes=1)
        blocked[name] = (group, group * frac[..., None])
    total = sum(b for _, b in blocked.values())
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        for name, (group, b) in blocked.items():
            part = np.where(total > 0, b / total, 0.0)
            new = np.maximum(group - lost * part, 0.0).astype(np.float32)
            for k, c in enumerate(groups[name]):
                out[c] = new[..., k]
    return out
