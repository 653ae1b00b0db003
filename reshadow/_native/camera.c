/* Per-pixel rays and points of reshadow.camera.Camera (ndc_rays, points). */
#include "native.h"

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
static int pixel_terms(PyObject **o, const char *fn, Arr *a, PixelTerms *t)
{
    if (t->w < 1 || t->h < 1) {
        PyErr_Format(PyExc_ValueError, "%s: a %zd x %zd image", fn, t->w, t->h);
        return -1;
    }
    const Py_ssize_t s3[] = {3}, s44[] = {4, 4};
    if (arr_get(o[0], fn, "k0", E_F64, 0, 1, s3, &a[0]) < 0 ||
        arr_get(o[1], fn, "ku", E_F64, 0, 1, s3, &a[1]) < 0 ||
        arr_get(o[2], fn, "kv", E_F64, 0, 1, s3, &a[2]) < 0 ||
        arr_get(o[3], fn, "wc", E_F64, 0, 1, s3, &a[3]) < 0 ||
        arr_get(o[4], fn, "c", E_F64, 0, 2, s44, &a[4]) < 0)
        return -1;
    t->k0 = DATA(a[0], double);
    t->ku = DATA(a[1], double);
    t->kv = DATA(a[2], double);
    t->wc = DATA(a[3], double);
    t->c = DATA(a[4], double);
    return 0;
}

/* The ray of pixel (r, q): u = ((q + shift) + dx) / width and v = ((r +
 * shift) + dy) / height, the sums of Camera.pixel_ndc in their order. */
static inline void pixel_terms_ray(const PixelTerms *t, Py_ssize_t r,
                                   Py_ssize_t q, double *org, double *dir)
{
    ray_of(((double)q + t->shift + t->sx) / (double)t->w,
           ((double)r + t->shift + t->sy) / (double)t->h, t->k0, t->ku, t->kv,
           t->wc, t->c, t->offset, org, dir);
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

/* points_at(depth, origin, direction, planar, rows, cols, out): the points
 * of pixels (rows[m], cols[m]) of depth (h, w) into out (n, 3); origin and
 * direction (h * w, 3), row-major. */
PyObject *k_points_at(PyObject *self, PyObject *args)
{
    static const char *fn = "points_at";
    int planar;
    Arr a[6] = {0};
    PyObject *ret = NULL;
    Py_ssize_t h, w, n;
    if (pixel_query_args(args, fn, a, &planar, &h, &w, &n) < 0)
        goto done;
    const double *z = DATA(a[0], double), *org = DATA(a[1], double);
    const double *dir = DATA(a[2], double);
    const int64_t *rows = DATA(a[3], int64_t), *cols = DATA(a[4], int64_t);
    double *out = DATA(a[5], double);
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
        point_at(z[i], org + 3 * i, dir + 3 * i, planar, out + 3 * m);
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        index_error(fn, "rows`/`cols");
        goto done;
    }
    RETURN_NONE(ret);
done:
    arr_release(a, 6);
    return ret;
}

/* extent_along(depth, origin, direction, planar, axis, zdeep, out): over
 * the points at depth[i] (n,) on rays i (origin, direction (n, 3)) that are
 * finite, and with a finite zdeep their rays' points at camera-space z =
 * zdeep, out (3,) = the smallest and largest axis . p and the largest
 * |coordinate| (inf, -inf, 0 when there is none). One pass, no points
 * stored. */
PyObject *k_extent_along(PyObject *self, PyObject *args)
{
    static const char *fn = "extent_along";
    PyObject *o[5];
    int planar;
    double zdeep;
    Arr a[5] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOpOdO:extent_along", &o[0], &o[1], &o[2],
                          &planar, &o[3], &zdeep, &o[4]))
        return NULL;
    const Py_ssize_t s1[] = {ANY}, s3[] = {3};
    if (arr_get(o[0], fn, "depth", E_F64, 0, 1, s1, &a[0]) < 0)
        goto done;
    Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn3[] = {n, 3};
    if (arr_get(o[1], fn, "origin", E_F64, 0, 2, sn3, &a[1]) < 0 ||
        arr_get(o[2], fn, "direction", E_F64, 0, 2, sn3, &a[2]) < 0 ||
        arr_get(o[3], fn, "axis", E_F64, 0, 1, s3, &a[3]) < 0 ||
        arr_get(o[4], fn, "out", E_F64, 1, 1, s3, &a[4]) < 0)
        goto done;
    const double *z = DATA(a[0], double), *org = DATA(a[1], double);
    const double *dir = DATA(a[2], double), *ax = DATA(a[3], double);
    double *out = DATA(a[4], double);
    const int deep = isfinite(zdeep);
    double lo = INFINITY, hi = -INFINITY, big = 0.0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN) \
    reduction(min : lo) reduction(max : hi, big)
    for (Py_ssize_t i = 0; i < n; i++) {
        double p[3];
        point_at(z[i], org + 3 * i, dir + 3 * i, planar, p);
        if (!(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2])))
            continue;
        for (int m = 0; m < 1 + deep; m++) {
            if (m == 1) {
                const double *oi = org + 3 * i, *di = dir + 3 * i;
                double t = (zdeep - oi[2]) / di[2];
                for (int k = 0; k < 3; k++)
                    p[k] = oi[k] + t * di[k];
                if (!(isfinite(p[0]) && isfinite(p[1]) && isfinite(p[2])))
                    continue;
            }
            double v = ax[0] * p[0] + ax[1] * p[1] + ax[2] * p[2];
            lo = v < lo ? v : lo;
            hi = v > hi ? v : hi;
            for (int k = 0; k < 3; k++)
                big = fabs(p[k]) > big ? fabs(p[k]) : big;
        }
    }
    Py_END_ALLOW_THREADS
    out[0] = lo;
    out[1] = hi;
    out[2] = big;
    RETURN_NONE(ret);
done:
    arr_release(a, 5);
    return ret;
}
