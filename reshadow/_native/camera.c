/* Per-pixel rays and points of reshadow.camera.Camera (ndc_rays, points). */
#include "native.h"

/* ndc_rays(u, v, k0, ku, kv, wc, c, offset, origin, direction):
 * rays through NDC (u[i], v[i]) into origin (n, 3, zeros on entry: written
 * only with offset), direction (n, 3).
 * k0, ku, kv: the affine direction's vectors; wc, c: the camera-to-NDC
 * matrix's W column (3,) and the matrix (4, 4); offset: false for a pinhole
 * at the origin (origins stay 0). */
PyObject *k_ndc_rays(PyObject *self, PyObject *args)
{
    static const char *fn = "ndc_rays";
    PyObject *o[9];
    int offset;
    Arr a[9] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOOpOO:ndc_rays", &o[0], &o[1], &o[2],
                          &o[3], &o[4], &o[5], &o[6], &offset, &o[7], &o[8]))
        return NULL;
    const Py_ssize_t s1[] = {ANY}, s3[] = {3}, s44[] = {4, 4};
    if (arr_get(o[0], fn, "u", E_F64, 0, 1, s1, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn[] = {n}, sn3[] = {n, 3};
    if (arr_get(o[1], fn, "v", E_F64, 0, 1, sn, &a[1]) < 0 ||
        arr_get(o[2], fn, "k0", E_F64, 0, 1, s3, &a[2]) < 0 ||
        arr_get(o[3], fn, "ku", E_F64, 0, 1, s3, &a[3]) < 0 ||
        arr_get(o[4], fn, "kv", E_F64, 0, 1, s3, &a[4]) < 0 ||
        arr_get(o[5], fn, "wc", E_F64, 0, 1, s3, &a[5]) < 0 ||
        arr_get(o[6], fn, "c", E_F64, 0, 2, s44, &a[6]) < 0 ||
        arr_get(o[7], fn, "origin", E_F64, 1, 2, sn3, &a[7]) < 0 ||
        arr_get(o[8], fn, "direction", E_F64, 1, 2, sn3, &a[8]) < 0)
        goto done;
    const double *u = DATA(a[0], double), *v = DATA(a[1], double);
    const double *k0 = DATA(a[2], double), *ku = DATA(a[3], double);
    const double *kv = DATA(a[4], double), *wc = DATA(a[5], double);
    const double *c = DATA(a[6], double);
    double *org = DATA(a[7], double), *dir = DATA(a[8], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++)
        ray_of(u[i], v[i], k0, ku, kv, wc, c, offset, org + 3 * i, dir + 3 * i);
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 9);
    return ret;
}

/* pixel_rays(width, height, shift, dx, dy, k0, ku, kv, wc, c, offset,
 * origin, direction): ndc_rays of every pixel's sample point, row by row,
 * without the NDC arrays (pixel_terms_ray). origin (zeros on entry, as
 * ndc_rays'), direction (height * width, 3). */
PyObject *k_pixel_rays(PyObject *self, PyObject *args)
{
    static const char *fn = "pixel_rays";
    PyObject *o[7];
    PixelTerms t;
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "nndddOOOOOpOO:pixel_rays", &t.w, &t.h,
                          &t.shift, &t.sx, &t.sy, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &t.offset, &o[5], &o[6]))
        return NULL;
    if (pixel_terms(o, fn, a, &t) < 0)
        goto done;
    const Py_ssize_t sn3[] = {t.w * t.h, 3};
    if (arr_get(o[5], fn, "origin", E_F64, 1, 2, sn3, &a[5]) < 0 ||
        arr_get(o[6], fn, "direction", E_F64, 1, 2, sn3, &a[6]) < 0)
        goto done;
    double *org = DATA(a[5], double), *dir = DATA(a[6], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (t.w * t.h > PAR_MIN)
    for (Py_ssize_t r = 0; r < t.h; r++)
        for (Py_ssize_t q = 0; q < t.w; q++)
            pixel_terms_ray(&t, r, q, org + 3 * (r * t.w + q),
                            dir + 3 * (r * t.w + q));
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* pixel_points(width, height, shift, dx, dy, k0, ku, kv, wc, c, offset,
 * depth, planar, out): points(depth, *pixel_rays(...)) in one pass, each
 * pixel's ray made as pixel_rays makes it and dropped once its point is
 * out: the same values bit for bit, without the rays' two (h * w, 3)
 * arrays. depth (height * width,), out (height * width, 3). */
PyObject *k_pixel_points(PyObject *self, PyObject *args)
{
    static const char *fn = "pixel_points";
    PyObject *o[7];
    PixelTerms t;
    int planar;
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "nndddOOOOOpOpO:pixel_points", &t.w, &t.h,
                          &t.shift, &t.sx, &t.sy, &o[0], &o[1], &o[2], &o[3],
                          &o[4], &t.offset, &o[5], &planar, &o[6]))
        return NULL;
    if (pixel_terms(o, fn, a, &t) < 0)
        goto done;
    const Py_ssize_t sn[] = {t.w * t.h}, sn3[] = {t.w * t.h, 3};
    if (arr_get(o[5], fn, "depth", E_F64, 0, 1, sn, &a[5]) < 0 ||
        arr_get(o[6], fn, "out", E_F64, 1, 2, sn3, &a[6]) < 0)
        goto done;
    const double *z = DATA(a[5], double);
    double *out = DATA(a[6], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (t.w * t.h > PAR_MIN)
    for (Py_ssize_t r = 0; r < t.h; r++) {
        for (Py_ssize_t q = 0; q < t.w; q++) {
            const Py_ssize_t i = r * t.w + q;
            /* the zeros pixel_rays' caller gives it, as its origin */
            double org[3] = {0.0, 0.0, 0.0}, dir[3];
            pixel_terms_ray(&t, r, q, org, dir);
            point_at(z[i], org, dir, planar, out + 3 * i);
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* points(depth, origin, direction, planar, out): out[i] = the point at
 * depth[i] (n,) on ray i (origin, direction (n, 3)); NaN where the depth is
 * not finite. */
PyObject *k_points(PyObject *self, PyObject *args)
{
    static const char *fn = "points";
    PyObject *o[4];
    int planar;
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOpO:points", &o[0], &o[1], &o[2], &planar,
                          &o[3]))
        return NULL;
    const Py_ssize_t s1[] = {ANY};
    if (arr_get(o[0], fn, "depth", E_F64, 0, 1, s1, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn3[] = {n, 3};
    if (arr_get(o[1], fn, "origin", E_F64, 0, 2, sn3, &a[1]) < 0 ||
        arr_get(o[2], fn, "direction", E_F64, 0, 2, sn3, &a[2]) < 0 ||
        arr_get(o[3], fn, "out", E_F64, 1, 2, sn3, &a[3]) < 0)
        goto done;
    const double *z = DATA(a[0], double), *org = DATA(a[1], double);
    const double *dir = DATA(a[2], double);
    double *out = DATA(a[3], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++)
        point_at(z[i], org + 3 * i, dir + 3 * i, planar, out + 3 * i);
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}

/* points_at(depth, rays, planar, rows, cols, out): the points of pixels
 * (rows[m], cols[m]) of depth (h, w) into out (n, 3); rays: the pixels'
 * (pixel_rays_get). */
PyObject *k_points_at(PyObject *self, PyObject *args)
{
    static const char *fn = "points_at";
    int planar;
    Arr a[9] = {0};
    PixelRays rays;
    PyObject *ret = NULL;
    Py_ssize_t h, w, n;
    if (pixel_query_args(args, fn, a, &rays, &planar, &h, &w, &n) < 0)
        goto done;
    const double *z = DATA(a[0], double);
    const int64_t *rows = DATA(a[1], int64_t), *cols = DATA(a[2], int64_t);
    double *out = DATA(a[3], double);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t m = 0; m < n; m++) {
        int64_t r = rows[m], cc = cols[m];
        if (r < 0 || r >= h || cc < 0 || cc >= w) {
            bad = 1;
            continue;
        }
        Py_ssize_t i = r * w + cc;
        double org[3], dir[3];
        pixel_ray(&rays, r, cc, org, dir);
        point_at(z[i], org, dir, planar, out + 3 * m);
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        index_error(fn, "rows`/`cols");
        goto done;
    }
    RETURN_NONE(ret);
done:
    arr_release(a, 9);
    return ret;
}

/* extent_along(depth, rays, planar, axes, zdeep, out): over the points
 * at depth (h, w) on the pixels' rays (pixel_rays_get) that are finite,
 * and with a finite zdeep their rays' points at camera-space z = zdeep,
 * out (2 k + 1,) = the smallest and largest axes[j] . p of each of the k
 * axes (k, 3), 1 <= k <= EXTENT_AXES, then the largest |coordinate| (inf,
 * -inf, 0 when there is none). One pass, no points stored. */
#define EXTENT_AXES 4
PyObject *k_extent_along(PyObject *self, PyObject *args)
{
    static const char *fn = "extent_along";
    PyObject *o[4];
    int planar;
    double zdeep;
    Arr a[8] = {0};
    PixelRays rays;
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOpOdO:extent_along", &o[0], &o[1], &planar,
                          &o[2], &zdeep, &o[3]))
        return NULL;
    const Py_ssize_t s2[] = {ANY, ANY}, sa[] = {ANY, 3};
    if (arr_get(o[0], fn, "depth", E_F64, 0, 2, s2, &a[0]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1), n = h * w;
    if (pixel_rays_get(o[1], fn, h, w, a + 3, &rays) < 0 ||
        arr_get(o[2], fn, "axes", E_F64, 0, 2, sa, &a[1]) < 0)
        goto done;
    const int k = (int)LEN(a[1], 0);
    if (k < 1 || k > EXTENT_AXES) {
        PyErr_Format(PyExc_ValueError, "%s: 1 to %d axes, got %d", fn,
                     EXTENT_AXES, k);
        goto done;
    }
    const Py_ssize_t so[] = {2 * k + 1};
    if (arr_get(o[3], fn, "out", E_F64, 1, 1, so, &a[2]) < 0)
        goto done;
    const double *z = DATA(a[0], double), *ax = DATA(a[1], double);
    double *out = DATA(a[2], double);
    const int deep = isfinite(zdeep);
    double lo[EXTENT_AXES], hi[EXTENT_AXES], big = 0.0;
    for (int j = 0; j < EXTENT_AXES; j++) {
        lo[j] = INFINITY;
        hi[j] = -INFINITY;
    }
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN) \
    reduction(min : lo[:EXTENT_AXES]) reduction(max : hi[:EXTENT_AXES], big)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t q = 0; q < w; q++) {
            const Py_ssize_t i = r * w + q;
            if (!isfinite(z[i]))
                continue; /* point_at's NaN point */
            double p[3], oi[3], di[3];
            pixel_ray(&rays, r, q, oi, di);
            point_at(z[i], oi, di, planar, p);
            if (!(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2])))
                continue;
            for (int m = 0; m < 1 + deep; m++) {
                if (m == 1) {
                    double t = (zdeep - oi[2]) / di[2];
                    for (int c = 0; c < 3; c++)
                        p[c] = oi[c] + t * di[c];
                    if (!(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2])))
                        continue;
                }
                for (int j = 0; j < k; j++) {
                    const double *aj = ax + 3 * j;
                    double v = aj[0] * p[0] + aj[1] * p[1] + aj[2] * p[2];
                    lo[j] = v < lo[j] ? v : lo[j];
                    hi[j] = v > hi[j] ? v : hi[j];
                }
                for (int c = 0; c < 3; c++)
                    big = fabs(p[c]) > big ? fabs(p[c]) : big;
            }
        }
    }
    Py_END_ALLOW_THREADS
    for (int j = 0; j < k; j++) {
        out[2 * j] = lo[j];
        out[2 * j + 1] = hi[j];
    }
    out[2 * k] = big;
    RETURN_NONE(ret);
done:
    arr_release(a, 8);
    return ret;
}
