"""The view layers of multi-part and multi-layer files, as renderers write
them: which part and channel holds each layer's beauty and depth, and one
ImageBuf of the layer picked (see :func:`reshadow.io.read.read_depth_image`).
"""

from __future__ import annotations

from ..errors import DepthImageError, OIIOError
from ._common import Z_NAMES, _check, _oiio

__all__ = ["parts_of", "layers_of", "pick_layer", "layer_imagebuf", "plain_parts"]

#: Pass names that hold a layer's beauty (Blender's ``<layer>.Combined.R``,
#: Nuke's ``rgba.R``) and its depth (``<layer>.Depth.Z``, ``depth.Z``).
_BEAUTY_PASSES = ("Combined", "RGBA", "rgba")
_DEPTH_PASSES = ("Depth", "depth")
#: Header attributes that describe one part's storage, not the image.
_PART_ONLY = ("name", "type", "openexr:chunkCount")


def _role(name: str) -> tuple[str, str] | None:
    """``(layer, role)`` of a channel name, role one of R G B A Z; else None.

    The renderers' conventions: the contract's ``R G B A Z`` (and ``depth.Z``,
    ``depth``) are the unnamed layer ``""``; Blender writes
    ``<layer>.Combined.R`` ... and ``<layer>.Depth.Z``; Nuke and OIIO write
    ``<layer>.R`` ... and ``<layer>.Z`` (or ``<layer>.depth.Z``), with the main
    layer as ``R G B A`` (or ``rgba.R`` ...) beside ``depth.Z``.
    """
    if name in Z_NAMES:
        return "", "Z"
    if name in ("R", "G", "B", "A"):
        return "", name
    prefix, _, comp = name.rpartition(".")
    if not prefix:
        return None
    layer, _, pass_ = prefix.rpartition(".")
    if comp in ("R", "G", "B", "A"):
        return (layer, comp) if pass_ in _BEAUTY_PASSES else (prefix, comp)
    if comp == "Z":
        return (layer, "Z") if pass_ in _DEPTH_PASSES else (prefix, "Z")
    if comp in _DEPTH_PASSES:
        return prefix, "Z"
    return None


def parts_of(path: str) -> list[tuple[int, str, list[str], tuple]]:
    """``(subimage, part name, channel names, data window)`` of every part."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OIIOError(f"{path}: cannot read: {oiio.geterror()}")
    parts = []
    try:
        s = 0
        while inp.seek_subimage(s, 0):
            spec = inp.spec()
            name = spec.getattribute("name")
            window = (spec.x, spec.y, spec.width, spec.height)
            parts.append((s, name or "", list(spec.channelnames), window))
            s += 1
    finally:
        inp.close()
    oiio.geterror()  # seeking past the last part leaves a message; not an error
    return parts


def layers_of(path: str, parts) -> dict[str, dict[str, tuple[int, int, str]]]:
    """Layers with a depth: layer -> role -> ``(subimage, channel, name)``."""
    found: dict[str, dict[str, list]] = {}
    for s, _, names, _ in parts:
        for c, n in enumerate(names):
            role = _role(n)
            if role is not None:
                found.setdefault(role[0], {}).setdefault(role[1], []).append((s, c, n))
    layers = {}
    for layer, roles in found.items():
        if "Z" not in roles:
            continue  # a light group or other colour layer, not a view layer
        for role, hits in roles.items():
            if len(hits) > 1:
                raise DepthImageError(
                    f"{path}: ambiguous {'depth' if role == 'Z' else role} in layer "
                    f"{_layer_label(layer)}: channels {', '.join(h[2] for h in hits)}"
                )
        layers[layer] = {role: hits[0] for role, hits in roles.items()}
    return layers


def _layer_label(layer: str) -> str:
    return repr(layer) if layer else "(default)"


def pick_layer(path: str, layers: dict, layer: str | None, parts) -> str:
    listed = ", ".join(_layer_label(k) for k in layers)
    if layer is not None:
        if layer in layers:
            return layer
        if not layers:
            raise DepthImageError(
                f"{path}: no layer {layer!r}: no layer has a depth channel "
                f"(parts: {', '.join(p[1] or str(p[0]) for p in parts)})"
            )
        raise DepthImageError(
            f"{path}: no layer {layer!r} with a depth channel (layers: {listed})"
        )
    if not layers:
        names = [n for p in parts for n in p[2]]
        raise DepthImageError(
            f"{path}: no depth channel (looked for {', '.join(Z_NAMES)}, "
            f"<layer>.Depth.Z, <layer>.Z; channels: {', '.join(names)})"
        )
    if len(layers) == 1:
        return next(iter(layers))
    if "" in layers:
        return ""
    raise DepthImageError(
        f"{path}: {len(layers)} layers have a depth ({listed}); pick one with "
        "layer= (-i:layer=NAME)"
    )


def layer_imagebuf(path: str, parts, roles: dict):
    """One ImageBuf with the layer's R G B A Z and the file's other channels.

    Every part of the depth's data window is kept: channels of other layers,
    Cryptomatte and light groups under their full names. Dropped: parts of
    another size, and channels whose names would read as this layer's beauty
    or depth (the bare ``R G B A Z`` of another layer).
    """
    oiio = _oiio()
    zs = roles["Z"][0]
    window = parts[zs][3]
    picked = {roles[r][:2]: r for r in ("R", "G", "B", "A", "Z") if r in roles}
    reserved = {"R", "G", "B", "A", *Z_NAMES}
    bufs = {}

    def part_buf(s):
        if s not in bufs:
            buf = oiio.ImageBuf(path, s, 0)
            if not buf.read(s, 0, force=True) or buf.has_error:
                raise OIIOError(f"{path}: cannot read part {s}: {buf.geterror()}")
            bufs[s] = buf
        return bufs[s]

    pieces = []  # (subimage, channel indices, new names), in output order
    for r in ("R", "G", "B", "A", "Z"):
        if r in roles:
            pieces.append((roles[r][0], (roles[r][1],), (r,)))
    for s, _, names, win in parts:
        if win != window:
            continue
        keep = [
            (c, n)
            for c, n in enumerate(names)
            if (s, c) not in picked and n not in reserved
        ]
        if keep:
            pieces.append((s, tuple(c for c, _ in keep), tuple(n for _, n in keep)))
    out = None
    for s, chans, names in pieces:
        piece = oiio.ImageBufAlgo.channels(part_buf(s), chans, newchannelnames=names)
        _check(piece, f"{path}: part {s}")
        out = piece if out is None else oiio.ImageBufAlgo.channel_append(out, piece)
        _check(out, f"{path}: part {s}")
    # Header: the first part's (Blender keeps its metadata there), then the
    # depth's and the beauty's; not the part names
    spec = out.specmod()
    for s in dict.fromkeys((0, zs, roles.get("R", roles["Z"])[0])):
        for a in part_buf(s).spec().extra_attribs:
            if a.name in _PART_ONLY or a.name.startswith("oiio:"):
                continue
            if spec.getattribute(a.name) is None:
                spec.attribute(a.name, a.type, a.value)
    for name in _PART_ONLY:
        spec.erase_attribute(name)
    return out


def plain_parts(parts) -> bool:
    """True for one part with a depth channel and no view-layer channels."""
    names = parts[0][2]
    bare = ("R", "G", "B", "A", *Z_NAMES)
    return (
        len(parts) == 1
        and any(n in Z_NAMES for n in names)
        and not any(n not in bare and (_role(n) or "?")[0] == "" for n in names)
    )
