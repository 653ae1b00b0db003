/* Unit normals of point grids by central differences (reshadow.surface). */
#include "native.h"

#include <stdlib.h>

/* Whether grid p (h, w, 3) has a point at pixel i: valid[i] where a mask
 * is given, else a finite x. */
static inline int has_point(const double *p, const unsigned char *valid,
                            Py_ssize_t i)
{
    return valid != NULL ? valid[i] : isfinite(p[3 * i]);
}

/* Coordinate k of the difference of grid p at (r, c) along (dr, dc):
 * central where both neighbours have a point, one-sided where one has,
 * NaN where neither has. */
static inline double grid_diff(const double *p, const unsigned char *valid,
                               Py_ssize_t h, Py_ssize_t w, Py_ssize_t r,
                               Py_ssize_t c, int dr, int dc, int k)
{
    Py_ssize_t rb = r - dr, cb = c - dc, rf = r + dr, cf = c + dc;
    int fb = rb >= 0 && cb >= 0 && has_point(p, valid, rb * w + cb);
    int ff = rf < h && cf < w && has_point(p, valid, rf * w + cf);
    if (fb && ff)
        return 0.5 * (p[3 * (rf * w + cf) + k] - p[3 * (rb * w + cb) + k]);
    if (ff)
        return p[3 * (rf * w + cf) + k] - p[3 * (r * w + c) + k];
    if (fb)
        return p[3 * (r * w + c) + k] - p[3 * (rb * w + cb) + k];
    return NAN;
}

/* Unit normal of grid p at (r, c) into out[0..2]: turned to face the
 * camera (negative z), NaN where the pixel has no point or the normal no
 * length. */
static inline void grid_normal_in(const double *p, const unsigned char *valid,
                                  Py_ssize_t h, Py_ssize_t w, Py_ssize_t r,
                                  Py_ssize_t c, double *out)
{
    double ux = grid_diff(p, valid, h, w, r, c, 0, 1, 0);
    double uy = grid_diff(p, valid, h, w, r, c, 0, 1, 1);
    double uz = grid_diff(p, valid, h, w, r, c, 0, 1, 2);
    double vx = grid_diff(p, valid, h, w, r, c, 1, 0, 0);
    double vy = grid_diff(p, valid, h, w, r, c, 1, 0, 1);
    double vz = grid_diff(p, valid, h, w, r, c, 1, 0, 2);
    double nx = uy * vz - uz * vy;
    double ny = uz * vx - ux * vz;
    double nz = ux * vy - uy * vx;
    double n = sqrt(nx * nx + ny * ny + nz * nz);
    if (!has_point(p, valid, r * w + c) || !(n > 0)) {
        out[0] = out[1] = out[2] = NAN;
        return;
    }
    double s = nz > 0 ? -1.0 / n : 1.0 / n;
    out[0] = nx * s;
    out[1] = ny * s;
    out[2] = nz * s;
}

static inline void grid_normal(const double *p, Py_ssize_t h, Py_ssize_t w,
                               Py_ssize_t r, Py_ssize_t c, double *out)
{
    grid_normal_in(p, NULL, h, w, r, c, out);
}

/* grid_normals(p, out): the normals of every pixel of p (h, w, 3) into
 * out (h * w, 3), row-major. */
PyObject *k_grid_normals(PyObject *self, PyObject *args)
{
    static const char *fn = "grid_normals";
    PyObject *o[2];
    Arr a[2] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OO:grid_normals", &o[0], &o[1]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, ANY, 3};
    if (arr_get(o[0], fn, "p", E_F64, 0, 3, sp, &a[0]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const Py_ssize_t so[] = {h * w, 3};
    if (arr_get(o[1], fn, "out", E_F64, 1, 2, so, &a[1]) < 0)
        goto done;
    const double *p = DATA(a[0], double);
    double *out = DATA(a[1], double);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++)
        for (Py_ssize_t c = 0; c < w; c++)
            grid_normal(p, h, w, r, c, out + 3 * (r * w + c));
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 2);
    return ret;
}

/* grid_normals_valid(p, valid, out): the normals of grid p (h, w, 3)
 * whose pixels with a point are those of valid (h, w), at those pixels
 * only, in row-major order into out (count of valid, 3): the values of
 * grid_normals on p with NaN at every other pixel, without that copy. */
PyObject *k_grid_normals_valid(PyObject *self, PyObject *args)
{
    static const char *fn = "grid_normals_valid";
    PyObject *o[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    Py_ssize_t *first = NULL;
    if (!PyArg_ParseTuple(args, "OOO:grid_normals_valid", &o[0], &o[1], &o[2]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, ANY, 3};
    if (arr_get(o[0], fn, "p", E_F64, 0, 3, sp, &a[0]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const Py_ssize_t sv[] = {h, w}, so[] = {ANY, 3};
    if (arr_get(o[1], fn, "valid", E_BOOL, 0, 2, sv, &a[1]) < 0 ||
        arr_get(o[2], fn, "out", E_F64, 1, 2, so, &a[2]) < 0)
        goto done;
    const double *p = DATA(a[0], double);
    const unsigned char *valid = DATA(a[1], unsigned char);
    double *out = DATA(a[2], double);
    first = malloc((h + 1) * sizeof *first);
    if (first == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    /* Each row's first output row: the valid pixels before it */
    first[0] = 0;
    for (Py_ssize_t r = 0; r < h; r++) {
        Py_ssize_t k = 0;
        for (Py_ssize_t c = 0; c < w; c++)
            k += valid[r * w + c] != 0;
        first[r + 1] = first[r] + k;
    }
    if (first[h] != LEN(a[2], 0)) {
        PyErr_Format(PyExc_ValueError,
                     "%s: `out` has %zd rows, expected %zd (the valid pixels)",
                     fn, LEN(a[2], 0), first[h]);
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        Py_ssize_t k = first[r];
        for (Py_ssize_t c = 0; c < w; c++)
            if (valid[r * w + c])
                grid_normal_in(p, valid, h, w, r, c, out + 3 * k++);
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    free(first);
    arr_release(a, 3);
    return ret;
}

/* grid_normals_at(p, rows, cols, out): grid_normals at pixels
 * (rows[i], cols[i]) only, into out (n, 3). */
PyObject *k_grid_normals_at(PyObject *self, PyObject *args)
{
    static const char *fn = "grid_normals_at";
    PyObject *o[4];
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOO:grid_normals_at", &o[0], &o[1], &o[2],
                          &o[3]))
        return NULL;
    const Py_ssize_t sp[] = {ANY, ANY, 3}, s1[] = {ANY};
    if (arr_get(o[0], fn, "p", E_F64, 0, 3, sp, &a[0]) < 0 ||
        arr_get(o[1], fn, "rows", E_I64, 0, 1, s1, &a[1]) < 0)
        goto done;
    Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1), n = LEN(a[1], 0);
    const Py_ssize_t sn[] = {n}, sn3[] = {n, 3};
    if (arr_get(o[2], fn, "cols", E_I64, 0, 1, sn, &a[2]) < 0 ||
        arr_get(o[3], fn, "out", E_F64, 1, 2, sn3, &a[3]) < 0)
        goto done;
    const double *p = DATA(a[0], double);
    const int64_t *rows = DATA(a[1], int64_t), *cols = DATA(a[2], int64_t);
    double *out = DATA(a[3], double);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t i = 0; i < n; i++) {
        if (rows[i] < 0 || rows[i] >= h || cols[i] < 0 || cols[i] >= w) {
            bad = 1;
            continue;
        }
        grid_normal(p, h, w, rows[i], cols[i], out + 3 * i);
    }
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "rows`/`cols");
    else
        RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}

/* grid_normals_of_depth(depth, rays, planar, rows, cols, out[, points]):
 * grid_normals_at of the camera's point grid of depth (h, w), whose points
 * are computed for each pixel and its four edge neighbours only (rays: the
 * pixels', pixel_rays_get). A neighbour outside the image counts as one
 * without depth, as at the full grid's border: the same normals. */
/* grid_normals_of_depth's loop over n pixels (rows, cols), also writing
 * each pixel's own point as points_at makes it into pts (NULL: not). 1 if
 * an index is out of range. Needs no GIL. */
static int normals_of_depth(const double *z, const PixelRays *rays,
                            int planar, Py_ssize_t h, Py_ssize_t w,
                            const int64_t *rows, const int64_t *cols,
                            Py_ssize_t n, double *out, double *pts)
{
    int bad = 0;
#pragma omp parallel for schedule(static) if (n > PAR_MIN) reduction(| : bad)
    for (Py_ssize_t m = 0; m < n; m++) {
        int64_t r = rows[m], c = cols[m];
        if (r < 0 || r >= h || c < 0 || c >= w) {
            bad = 1;
            continue;
        }
        /* The centre and its four edge neighbours: grid_normal reads no
         * corner of the patch */
        double patch[27];
        for (int da = 0; da < 3; da++) {
            for (int db = 0; db < 3; db++) {
                int64_t rr = r + da - 1, cc = c + db - 1;
                double *q = patch + 3 * (3 * da + db);
                if (da != 1 && db != 1)
                    continue; /* a corner: never read */
                int inside = rr >= 0 && rr < h && cc >= 0 && cc < w;
                Py_ssize_t i = rr * w + cc;
                if (da == 1 && db == 1 && pts != NULL) {
                    /* its own point, finite depth or not, as points_at */
                    double org[3], dir[3];
                    pixel_ray(rays, rr, cc, org, dir);
                    point_at(z[i], org, dir, planar, pts + 3 * m);
                }
                if (inside && isfinite(z[i])) {
                    if (da == 1 && db == 1 && pts != NULL) {
                        for (int k = 0; k < 3; k++)
                            q[k] = pts[3 * m + k];
                        continue;
                    }
                    double org[3], dir[3];
                    pixel_ray(rays, rr, cc, org, dir);
                    point_at(z[i], org, dir, planar, q);
                } else {
                    /* outside, or no depth: point_at's NaN point */
                    q[0] = q[1] = q[2] = NAN;
                }
            }
        }
        grid_normal(patch, 3, 3, 1, 1, out + 3 * m);
    }
    return bad;
}

PyObject *k_grid_normals_of_depth(PyObject *self, PyObject *args)
{
    static const char *fn = "grid_normals_of_depth";
    int planar;
    Arr a[10] = {0};
    PixelRays rays;
    PyObject *ret = NULL, *head = NULL, *pob = Py_None;
    Py_ssize_t h, w, n;
    /* (depth, rays, planar, rows, cols, out[, points]) */
    Py_ssize_t nargs = PyTuple_GET_SIZE(args);
    if (nargs == 7)
        pob = PyTuple_GET_ITEM(args, 6);
    head = PyTuple_GetSlice(args, 0, nargs == 7 ? 6 : nargs);
    if (head == NULL)
        goto done;
    if (pixel_query_args(head, fn, a, &rays, &planar, &h, &w, &n) < 0)
        goto done;
    double *pts = NULL;
    if (pob != Py_None) {
        const Py_ssize_t sn3[] = {n, 3};
        if (arr_get(pob, fn, "points", E_F64, 1, 2, sn3, &a[9]) < 0)
            goto done;
        pts = DATA(a[9], double);
    }
    const double *z = DATA(a[0], double);
    const int64_t *rows = DATA(a[1], int64_t), *cols = DATA(a[2], int64_t);
    double *out = DATA(a[3], double);
    int bad;
    Py_BEGIN_ALLOW_THREADS
    bad = normals_of_depth(z, &rays, planar, h, w, rows, cols, n, out, pts);
    Py_END_ALLOW_THREADS
    if (bad)
        index_error(fn, "rows`/`cols");
    else
        RETURN_NONE(ret);
done:
    Py_XDECREF(head);
    arr_release(a, 10);
    return ret;
}
