/* _reshadow_native: the compiled kernels of reshadow's default path.
 *
 * Each function takes its arrays (inputs and preallocated outputs) through
 * the buffer protocol, checks them, and runs its loop with the GIL released
 * (OpenMP threads where the loop is large). The Python-level entry points,
 * which convert arguments first, are reshadow._camera_kernels,
 * reshadow.surface._kernels and reshadow.shadows.backends._kernels; the
 * heightfield ray backend's, reshadow.shadows.ray._heightfield. */
#include "native.h"

#define K(name, doc) {#name, k_##name, METH_VARARGS, doc}

static PyMethodDef methods[] = {
    K(ndc_rays, "ndc_rays(u, v, k0, ku, kv, wc, c, offset, origin, direction)"),
    K(pixel_rays, "pixel_rays(width, height, shift, dx, dy, k0, ku, kv, wc, c, "
                  "offset, origin, direction)"),
    K(pixel_points, "pixel_points(width, height, shift, dx, dy, k0, ku, kv, wc, "
                    "c, offset, depth, planar, out)"),
    K(points, "points(depth, origin, direction, planar, out)"),
    K(points_at, "points_at(depth, rays, planar, rows, cols, out)"),
    K(centre_front,
      "centre_front(points, valid, labels, rel, keep, cid, mid) -> (vertices, "
      "faces)"),
    K(boundary_edges, "boundary_edges(cid, mid, sel) -> edges"),
    K(face_bounds, "face_bounds(vertices, faces, out)"),
    K(back_rays,
      "back_rays(vertices, front, fseg, nseg, c, k0, ku, kv, planes, zs, "
      "centres) -> (used, vseg, d, zb)"),
    K(back_faces,
      "back_faces(vertices, used, d, zb, zlim, front, edges, move_rel, rel) "
      "-> (twins, faces)"),
    K(masked_mean, "masked_mean(x, mask, out)"),
    K(keep_triangles, "keep_triangles(vertices, cid, mid, ok, rel, keep)"),
    K(gather_faces, "gather_faces(cid, mid, keep, out)"),
    K(compact, "compact(nv, faces, used, out): faces int32 or int64"),
    K(nondegenerate, "nondegenerate(vertices, faces, rel, out)"),
    K(grid_normals, "grid_normals(p, out)"),
    K(grid_normals_at, "grid_normals_at(p, rows, cols, out)"),
    K(grid_normals_valid, "grid_normals_valid(p, valid, out)"),
    K(grid_normals_of_depth,
      "grid_normals_of_depth(depth, rays, planar, rows, cols, out[, points])"),
    K(label_corners,
      "label_corners(points, valid, labels, corner_pts, counts, owner)"),
    K(label_segments, "label_segments(valid, labels, out[, connectivity])"),
    K(corner_ids, "corner_ids(valid, owner, remap, cid)"),
    K(finite_rows, "finite_rows(p, out)"),
    K(shadow_rays,
      "shadow_rays(p, idx, origin, target, direction, nrm, off, rel, "
      "absolute, graze, o, d, t)"),
    K(jitter_points, "jitter_points(flat, o, d, centre, nrm, kmax, out)"),
    K(blend, "blend(A, za, B, zb, zeroisinf, out_rgba, out_z)"),
    K(light_irradiance,
      "light_irradiance(p, n, q, kind, centre, radius, axis, scale, intensity, "
      "out[, weights])"),
    K(normalize_shares, "normalize_shares(e, lo, hi)"),
    K(shade_channels,
      "shade_channels(img, idx, maps, wts, free, old, strength, channel, out, "
      "new)"),
    K(hf_project, "hf_project(v, P, pf, stats)"),
    K(hf_count,
      "hf_count(faces, pf, gx, gy, cell, gw, gh, slack, fpad, counts, cmin, "
      "cmax)"),
    K(hf_fill,
      "hf_fill(faces, pf, gx, gy, cell, gw, gh, slack, fpad, counts, cmin, "
      "cmax, start, items, irng, fmin, fmax)"),
    K(hf_pyramid, "hf_pyramid(fmin, fmax, off, dims)"),
    K(hf_slabs, "hf_slabs(v, faces, start, items, off, dims, spad, sl)"),
    K(hf_gaps, "hf_gaps(start, irng, off, dims, fmin, fmax, gap)"),
    K(hf_occluded,
      "hf_occluded(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin, "
      "fmax, start, items, irng, sl, gap, o, d, tmax, out)"),
    K(hf_maybe,
      "hf_maybe(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin, "
      "fmax, start, items, irng, sl, gap, o, d, tmax, out)"),
    K(hf_any_maybe,
      "hf_any_maybe(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin, "
      "fmax, start, items, irng, sl, gap, o, d, tmax, out) -> bool"),
    K(hf_proxy,
      "hf_proxy(depth, rays, planar, zdeep, P, gx, gy, cell, gw, gh, pad, "
      "fpad, fmin, fmax, box)"),
    K(hf_intersect,
      "hf_intersect(v, faces, P, lo, hi, gx, gy, cell, pad, off, dims, fmin, "
      "fmax, start, items, irng, sl, gap, o, d, t, prim)"),
    K(extent_along,
      "extent_along(depth, rays, planar, axes, zdeep, out)"),
    K(pair_excess, "pair_excess(d, axis, out)"),
    K(pixel_field, "pixel_field(d, ex, axis, out)"),
    K(jump_fields, "jump_fields(ld, scale, ex, ey, gx, gy)"),
    K(near_far, "near_far(ld, ex, ey, edges, valid, strong, occluding, occluded)"),
    K(largest_jump, "largest_jump(ld, plain=False) -> float"),
    K(several_components, "several_components(valid, connectivity) -> bool"),
    K(turn_excess, "turn_excess(points, usable, axis, out)"),
    K(crease_pixels, "crease_pixels(source, usable, angle, out)"),
    K(label_components, "label_components(a, b, out)"),
    K(upsample_fraction,
      "upsample_fraction(depth, ys, xs, step, coarse, depth_rel, spread, out, "
      "need, todo)"),
    K(block_depth, "block_depth(z, f, labels, out, lab)"),
    K(range_edges, "range_edges(fractions, jump, edges)"),
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT,
    "_reshadow_native",
    "Compiled kernels of reshadow's default path (buffer protocol, OpenMP).",
    -1,
    methods,
    NULL,
    NULL,
    NULL,
    NULL,
};

PyMODINIT_FUNC PyInit__reshadow_native(void) { return PyModule_Create(&module); }
