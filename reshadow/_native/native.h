/* Shared declarations of the _reshadow_native extension module.
 *
 * Arrays cross the boundary through the buffer protocol: every argument is
 * checked for element type, number of dimensions, shape, C contiguity and
 * (outputs) writability before any loop runs, so the kernels index raw
 * pointers without further checks. */
#ifndef RESHADOW_NATIVE_H
#define RESHADOW_NATIVE_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

/* Element types a kernel accepts. */
enum elem { E_F64, E_F32, E_I64, E_I32, E_I16, E_BOOL };

/* One array argument: the buffer and what the checks need to name it. */
typedef struct {
    Py_buffer view;
    int held;
} Arr;

/* Shape entry that matches any length. */
#define ANY (-1)

/* Acquire `obj` as argument `name` of kernel `fn`: element type `el`,
 * `ndim` dimensions of lengths `shape` (ANY: any), C-contiguous, writable
 * when `out`. 0 on success; -1 with TypeError (not a buffer, wrong element
 * type) or ValueError (dimensions, shape, layout, read-only) set. */
int arr_get(PyObject *obj, const char *fn, const char *name, enum elem el,
            int out, int ndim, const Py_ssize_t *shape, Arr *a);

/* ValueError unless axis `axis` of `a` has length `n`. */
int arr_dim(const Arr *a, const char *fn, const char *name, int axis,
            Py_ssize_t n);

/* Release every held buffer of `arrs`. */
void arr_release(Arr *arrs, int n);

/* A kernel's result: None, a new reference in r. */
#define RETURN_NONE(r) ((r) = Py_None, Py_INCREF(Py_None))

#define DATA(a, T) ((T *)(a).view.buf)
#define LEN(a, k) ((a).view.shape[k])

/* IndexError naming `name` (set by the caller after the loop, which only
 * records that an index was out of range: the GIL is released there). */
void index_error(const char *fn, const char *name);

/* Python's max(a, b): b if b > a else a (NaN handling included), as the
 * numba kernels this module replaced evaluated it. */
static inline double pymax(double a, double b) { return b > a ? b : a; }

/* The point of pixel i (ray i) at depth z into out[0..2]: NaN where z is
 * not finite; `planar`: z is the camera-space z, else the distance along
 * the unit ray. */
static inline void point_at(double z, const double *origin,
                            const double *direction, int planar, double *out)
{
    if (!isfinite(z)) {
        out[0] = out[1] = out[2] = NAN;
        return;
    }
    double t = planar ? (z - origin[2]) / direction[2] : z;
    for (int k = 0; k < 3; k++)
        out[k] = origin[k] + t * direction[k];
}

/* The ray through NDC (u, v): its unit direction (towards increasing W)
 * into dir[0..2] and, for a camera that is not a pinhole at the origin
 * (offset), its point on z = 0 into org[0..2]; the numpy form's arithmetic
 * in its order. Without offset org is not written: the caller's zeros stay
 * (zeroed memory that is never written costs no page of its own). */
static inline void ray_of(double ui, double vi, const double *k0,
                          const double *ku, const double *kv,
                          const double *wc, const double *c, int offset,
                          double *org, double *dir)
{
    double dx = k0[0] + ui * ku[0] + vi * kv[0];
    double dy = k0[1] + ui * ku[1] + vi * kv[1];
    double dz = k0[2] + ui * ku[2] + vi * kv[2];
    double front = dx * wc[0] + dy * wc[1];
    front += dz * wc[2];
    double s = copysign(sqrt(dx * dx + dy * dy + dz * dz), front);
    dir[0] = dx / s;
    dir[1] = dy / s;
    dir[2] = dz / s;
    if (offset) {
        double ox = 0.0, oy = 0.0;
        double d1 = c[12] - ui * c[15];
        double d2 = c[13] - vi * c[15];
        double n1x = c[0] - ui * wc[0], n1y = c[4] - ui * wc[1];
        double n2x = c[1] - vi * wc[0], n2y = c[5] - vi * wc[1];
        double det = n1x * n2y - n1y * n2x;
        if (det != 0) {
            ox = (-d1 * n2y + d2 * n1y) / det;
            oy = (-d2 * n1x + d1 * n2x) / det;
        }
        org[0] = ox;
        org[1] = oy;
        org[2] = 0.0;
    }
}

/* The camera terms of a pass over every pixel (pixel_rays, pixel_points):
 * the image's size, the sample's shift and offsets (dx, dy), and the
 * affine direction's vectors, the W column and the camera-to-NDC matrix. */
typedef struct {
    Py_ssize_t w, h;
    double shift, sx, sy;
    int offset;
    const double *k0, *ku, *kv, *wc, *c;
} PixelTerms;

/* t's arrays from o[0..4] (k0, ku, kv, wc (3,), c (4, 4)) into a[0..4],
 * once the scalars are in t. 0, or -1 with an exception set. */
int pixel_terms(PyObject **o, const char *fn, Arr *a, PixelTerms *t);

/* The ray of pixel (r, q): u = ((q + shift) + dx) / width and v = ((r +
 * shift) + dy) / height, the sums of Camera.pixel_ndc in their order. */
static inline void pixel_terms_ray(const PixelTerms *t, Py_ssize_t r,
                                   Py_ssize_t q, double *org, double *dir)
{
    ray_of(((double)q + t->shift + t->sx) / (double)t->w,
           ((double)r + t->shift + t->sy) / (double)t->h, t->k0, t->ku, t->kv,
           t->wc, t->c, t->offset, org, dir);
}

/* A source of pixel-centre rays: the rays' arrays (o, d: (h * w, 3)), or,
 * with o NULL, the camera's terms t, each ray made as pixel_rays makes it
 * (the same values bit for bit, without the two arrays). */
typedef struct {
    const double *o, *d;
    PixelTerms t;
} PixelRays;

/* pixel_rays_get(ob, fn, h, w, a, r): r from `rays` ob, a tuple: (origin,
 * direction), arrays (h * w, 3), into a[0..1]; or (width, height, shift,
 * dx, dy, k0, ku, kv, wc, c, offset), pixel_rays' terms for an h x w
 * image, into a[0..4]. a has 5 slots. 0, or -1 with an exception set. */
int pixel_rays_get(PyObject *ob, const char *fn, Py_ssize_t h, Py_ssize_t w,
                   Arr *a, PixelRays *r);

/* The ray of pixel (row, col) from r: org, dir (3,) each. By row and
 * column, not by the flat index: a per-pixel pass makes millions of rays,
 * and splitting an index again costs a 64-bit division each. */
static inline void pixel_ray(const PixelRays *r, Py_ssize_t row,
                             Py_ssize_t col, double *org, double *dir)
{
    if (r->o != NULL) {
        const Py_ssize_t i = row * r->t.w + col;
        for (int k = 0; k < 3; k++) {
            org[k] = r->o[3 * i + k];
            dir[k] = r->d[3 * i + k];
        }
        return;
    }
    /* the zeros pixel_rays' caller gives it, as its origin */
    org[0] = org[1] = org[2] = 0.0;
    pixel_terms_ray(&r->t, row, col, org, dir);
}

/* The arguments of a per-pixel query of a depth image, (depth, rays,
 * planar, rows, cols, out): a[0] depth (h, w) float64, a[1] rows and a[2]
 * cols (n,) int64, a[3] out (n, 3), a[4..8] the rays (pixel_rays_get). 0,
 * or -1 with an exception set. */
int pixel_query_args(PyObject *args, const char *fn, Arr *a, PixelRays *rays,
                     int *planar, Py_ssize_t *h, Py_ssize_t *w, Py_ssize_t *n);

/* Triangle (o, a, b) is finite and its doubled area exceeds rel * (longest
 * edge)^2: the reconstruction's degeneracy test. Edges are taken relative
 * to o: exact differences even far from the origin. */
static inline int proper_triangle(const double *po, const double *pa,
                                  const double *pb, double rel)
{
    double ux = pa[0] - po[0], uy = pa[1] - po[1], uz = pa[2] - po[2];
    double vx = pb[0] - po[0], vy = pb[1] - po[1], vz = pb[2] - po[2];
    double cx = uy * vz - uz * vy;
    double cy = uz * vx - ux * vz;
    double cz = ux * vy - uy * vx;
    double area2 = sqrt(cx * cx + cy * cy + cz * cz);
    double e = pymax(ux * ux + uy * uy + uz * uz, vx * vx + vy * vy + vz * vz);
    double dx = ux - vx, dy = uy - vy, dz = uz - vz;
    e = pymax(e, dx * dx + dy * dy + dz * dz);
    /* NaN/inf compare false: non-finite triangles are dropped too */
    return area2 > rel * e && isfinite(area2 + e);
}

/* segmentation.canny_depth's _excess rule: v less the larger of its two sides, a NaN side standing
 * in as the other, both NaN counting 0, a NaN result 0. */
static inline float side_excess(float v, float b, float f)
{
    if (isnan(b))
        b = f;
    if (isnan(f))
        f = b;
    float side = isnan(b) ? f : (isnan(f) ? b : (f > b ? f : b));
    if (isnan(side))
        side = 0.0f;
    float ex = v - side;
    return isnan(ex) ? 0.0f : ex;
}

/* 0 if `axis` is 0 or 1, else -1 with ValueError set (kernel `fn`). */
static inline int check_axis(const char *fn, int axis)
{
    if (axis == 0 || axis == 1)
        return 0;
    PyErr_Format(PyExc_ValueError, "%s: `axis` must be 0 or 1, got %d", fn, axis);
    return -1;
}

/* 0 if `connectivity` is 4 or 8, else -1 with ValueError set. */
static inline int check_connectivity(const char *fn, int connectivity)
{
    if (connectivity == 4 || connectivity == 8)
        return 0;
    PyErr_Format(PyExc_ValueError, "%s: `connectivity` must be 4 or 8, got %d",
                 fn, connectivity);
    return -1;
}

/* Loops over fewer items run on the calling thread: waking the OpenMP
 * team costs more than such a loop's work. */
#define PAR_MIN 2048

/* Kernels: module-level functions, one per Python kernel. */
PyObject *k_ndc_rays(PyObject *self, PyObject *args);
PyObject *k_pixel_rays(PyObject *self, PyObject *args);
PyObject *k_pixel_points(PyObject *self, PyObject *args);
PyObject *k_points(PyObject *self, PyObject *args);
PyObject *k_points_at(PyObject *self, PyObject *args);
PyObject *k_keep_triangles(PyObject *self, PyObject *args);
PyObject *k_centre_front(PyObject *self, PyObject *args);
PyObject *k_boundary_edges(PyObject *self, PyObject *args);
PyObject *k_face_bounds(PyObject *self, PyObject *args);
PyObject *k_back_rays(PyObject *self, PyObject *args);
PyObject *k_back_faces(PyObject *self, PyObject *args);
PyObject *k_masked_mean(PyObject *self, PyObject *args);
PyObject *k_hf_maybe(PyObject *self, PyObject *args);
PyObject *k_hf_any_maybe(PyObject *self, PyObject *args);
PyObject *k_hf_proxy(PyObject *self, PyObject *args);
PyObject *k_gather_faces(PyObject *self, PyObject *args);
PyObject *k_compact(PyObject *self, PyObject *args);
PyObject *k_nondegenerate(PyObject *self, PyObject *args);
PyObject *k_grid_normals(PyObject *self, PyObject *args);
PyObject *k_grid_normals_at(PyObject *self, PyObject *args);
PyObject *k_grid_normals_valid(PyObject *self, PyObject *args);
PyObject *k_grid_normals_of_depth(PyObject *self, PyObject *args);
PyObject *k_label_corners(PyObject *self, PyObject *args);
PyObject *k_label_segments(PyObject *self, PyObject *args);
PyObject *k_corner_ids(PyObject *self, PyObject *args);
PyObject *k_finite_rows(PyObject *self, PyObject *args);
PyObject *k_shadow_rays(PyObject *self, PyObject *args);
PyObject *k_jitter_points(PyObject *self, PyObject *args);
PyObject *k_blend(PyObject *self, PyObject *args);
PyObject *k_shade_channels(PyObject *self, PyObject *args);
PyObject *k_light_irradiance(PyObject *self, PyObject *args);
PyObject *k_normalize_shares(PyObject *self, PyObject *args);
PyObject *k_hf_project(PyObject *self, PyObject *args);
PyObject *k_hf_count(PyObject *self, PyObject *args);
PyObject *k_hf_fill(PyObject *self, PyObject *args);
PyObject *k_hf_pyramid(PyObject *self, PyObject *args);
PyObject *k_hf_gaps(PyObject *self, PyObject *args);
PyObject *k_hf_slabs(PyObject *self, PyObject *args);
PyObject *k_hf_occluded(PyObject *self, PyObject *args);
PyObject *k_hf_intersect(PyObject *self, PyObject *args);
PyObject *k_pair_excess(PyObject *self, PyObject *args);
PyObject *k_pixel_field(PyObject *self, PyObject *args);
PyObject *k_largest_jump(PyObject *self, PyObject *args);
PyObject *k_jump_fields(PyObject *self, PyObject *args);
PyObject *k_near_far(PyObject *self, PyObject *args);
PyObject *k_extent_along(PyObject *self, PyObject *args);
PyObject *k_several_components(PyObject *self, PyObject *args);
PyObject *k_turn_excess(PyObject *self, PyObject *args);
PyObject *k_crease_pixels(PyObject *self, PyObject *args);
PyObject *k_label_components(PyObject *self, PyObject *args);
PyObject *k_upsample_fraction(PyObject *self, PyObject *args);
PyObject *k_range_edges(PyObject *self, PyObject *args);
PyObject *k_block_depth(PyObject *self, PyObject *args);

#endif
