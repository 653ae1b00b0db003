"""The contract's radiometry: how much light each light gives a surface point.

One implementation of what ``intensity × color`` means for each light type
(``../shared/CONTRACT.md``, "Lights"), used by the shadow engine to weigh
lights against each other at every pixel and by the reference renderer to
shade:

* ``point`` at q: radiant intensity I; irradiance ``I cos(theta) / r^2``.
* ``directional``: irradiance I on a surface facing it, ``I cos(theta)``.
* ``sphere`` (centre q, radius R): uniform radiance ``L = I / (pi R^2)`` over
  its surface, so that seen from afar it is a point light of intensity I.
  Integrated over its sample points (:meth:`Light.sample_points`, uniform
  on the sphere): each sample stands for ``4 pi R^2 / n`` of the surface
  and gives ``L dA cos(theta_l) cos(theta) / d^2``, ``theta_l`` at the
  light's surface (samples facing away give nothing). Sampled once, it is
  the point light at its centre (``I cos(theta) / r^2``: a uniform sphere's
  irradiance on a point that sees all of it); its one sample's own
  ``cos(theta_l)`` at the centre means nothing.
* ``rect`` (corner q, edges u, v, area A): one-sided, emitting towards
  ``-(u x v)`` (a USD ``RectLight``'s and Blender's area light's -Z, with u
  along the light's X and v along its Y), radiance ``L = I / A`` so that
  seen from afar along its axis it is a point light of intensity I.
* ``dome``: radiance I from every direction; an unoccluded surface receives
  ``pi I``; occluded, ``pi I`` times its cosine-weighted visible fraction of
  the hemisphere (:func:`hemisphere_directions`).

Colour multiplies each (``color``, per channel). All functions work on
points and normals in the lights' space.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "hemisphere_directions",
    "irradiance",
    "sample_weights",
]


def sample_weights(light, points, normals, samples: int) -> np.ndarray:
    """Irradiance from each of a light's sample points, no colour, no occlusion.

    Parameters
    ----------
    light : Light
        A point, directional, sphere or rect light.
    points : ndarray of shape (M, 3)
        Receiver points.
    normals : ndarray of shape (M, 3)
        Their unit normals (NaN: the receiver faces every light; cosine 1).
    samples : int
        The light's sample points for area lights
        (:meth:`Light.sample_points`, the same the shadow rays use).

    Returns
    -------
    weights : ndarray of float64, shape (S, M)
        S = 1 for point and directional lights, else `samples`; the sum over
        the first axis is the light's irradiance at each point (times
        ``intensity``, not its colour).
    """
    if light.type == "dome":
        raise ValueError("a dome light's irradiance depends on occlusion: use "
                         "irradiance(..., dome_visibility=)")  # fmt: skip
    p, n, args = _kernel_args(light, points, normals, samples)
    weights = np.empty((len(args[0]), len(p)))
    _light_irradiance(p, n, args, np.empty(len(p)), weights)
    return weights


def irradiance(light, points, normals, *, samples: int = 16, dome_visibility=None):
    """A light's irradiance at each point, per colour channel, unoccluded.

    Parameters
    ----------
    light : Light
    points, normals : ndarray of shape (M, 3)
    samples : int
        Sample points of an area light.
    dome_visibility : ndarray of shape (M,), optional
        For a dome: each point's cosine-weighted visible fraction of its
        hemisphere (1: nothing hides the sky). None: 1.

    Returns
    -------
    E : ndarray of float64, shape (M, 3)
    """
    colour = np.asarray(light.color, np.float64)
    if light.type == "dome":
        m = np.asarray(points).reshape(-1, 3).shape[0]
        vis = np.ones(m) if dome_visibility is None else np.asarray(dome_visibility)
        return (math.pi * light.intensity * vis)[:, None] * colour
    return _irradiance(light, points, normals, int(samples))[:, None] * colour


def _irradiance(light, points, normals, samples: int) -> np.ndarray:
    """(M,) float64: ``sample_weights(...).sum(0)`` in one compiled pass a
    point, without the (samples, M) weights of an area light (256 MB at
    1080p and 16 samples): the same terms, summed in the same order."""
    p, n, args = _kernel_args(light, points, normals, samples)
    out = np.empty(len(p))
    _light_irradiance(p, n, args, out)
    return out


def _kernel_args(light, points, normals, samples: int):
    """(points, normals, (kind, rows, centre, radius, axis, scale)) of the
    compiled formulas (``light_irradiance`` in ``reshadow/_native/shade.c``):
    a directional light's one row its unit direction towards it, a point
    light's (and a sphere's sampled once: its centre, the point light of its
    intensity) its position, an area light's its sample points."""
    p = np.ascontiguousarray(np.asarray(points, np.float64).reshape(-1, 3))
    n = np.ascontiguousarray(np.asarray(normals, np.float64).reshape(-1, 3))
    centre, axis, scale, radius = np.zeros(3), np.zeros(3), 1.0, 0.0
    if light.type == "directional":
        d = -np.asarray(light.direction, np.float64)
        kind, q = 3, (d / np.linalg.norm(d))[None]
    elif not light.is_area or (light.type == "sphere" and samples == 1):
        # A sphere sampled once: its centre, whose own cos(theta_l) means
        # nothing (module docstring)
        kind, q = 0, light.sample_points(1)[:1]
    else:
        q = light.sample_points(int(samples))
        centre = np.asarray(light.position, np.float64)
        if light.type == "sphere":
            kind, scale, radius = 1, 4.0 / len(q), float(light.radius)
        else:
            axis = -np.cross(np.asarray(light.u, np.float64), light.v)
            kind, axis, scale = 2, axis / np.linalg.norm(axis), 1.0 / len(q)
    q = np.ascontiguousarray(q, np.float64)
    return p, n, (q, kind, centre, radius, axis, scale, float(light.intensity))


def _light_irradiance(p, n, args, out, weights=None) -> None:
    """The compiled sum into `out` (M,), each row's term into `weights`."""
    import _reshadow_native as _native

    _native.light_irradiance(p, n, *args, out, weights)


def hemisphere_directions(normals, samples: int, *, seed: int = 0) -> np.ndarray:
    """Cosine-weighted directions about each normal, stratified.

    Parameters
    ----------
    normals : ndarray of shape (M, 3)
        Unit normals (NaN rows give NaN directions).
    samples : int
        Directions per point.
    seed : int
        Each point's pattern is the same stratified set turned by a rotation
        about its normal drawn from this seed, so that neighbouring pixels
        do not share their gaps (noise instead of bands).

    Returns
    -------
    directions : ndarray of float64, shape (samples, M, 3)
        Unit vectors; the fraction of them that reach the sky is the
        point's cosine-weighted visibility (each direction weighs the same).
    """
    nrm = np.asarray(normals, np.float64).reshape(-1, 3)
    m = len(nrm)
    k = int(samples)
    # A Fibonacci spiral on the unit disc, lifted to the hemisphere
    # (Malley's method): uniform on the disc is cosine-weighted above it
    i = np.arange(k) + 0.5
    r = np.sqrt(i / k)
    phi = math.pi * (1 + 5**0.5) * i
    rng = np.random.default_rng(seed)
    turn = rng.random(m) * 2 * math.pi
    ang = phi[:, None] + turn[None, :]
    x, y = r[:, None] * np.cos(ang), r[:, None] * np.sin(ang)
    z = np.sqrt(np.maximum(0.0, 1.0 - x * x - y * y))
    # An orthonormal frame about each normal (Frisvad's, without its
    # singularity: the branch on the sign of z)
    nx, ny, nz = nrm[:, 0], nrm[:, 1], nrm[:, 2]
    s = np.where(nz >= 0, 1.0, -1.0)
    a = -1.0 / (s + nz)
    b = nx * ny * a
    t1 = (1 + s * nx * nx * a, s * b, -s * nx)
    t2 = (b, s + ny * ny * a, -ny)
    # x t1 + y t2 + z n, one component at a time into the output: the same
    # products and sums, in the same order, without (samples, M, 3)
    # temporaries
    out = np.empty((k, m, 3))
    part = np.empty((k, m))
    for c in range(3):
        oc = out[..., c]
        np.multiply(x, t1[c], out=oc)
        oc += np.multiply(y, t2[c], out=part)
        oc += np.multiply(z, nrm[:, c], out=part)
    return out
