/* Creases and region merging of segmentation: the surface's turn along an
 * image axis and the creases it makes (segmentation.creases._turn_excess,
 * _crease_pixels), and the components of the small-region merge graph
 * (segmentation.regions._merge_small), with the arithmetic of the numpy
 * forms they replace. */
#include "native.h"

#include <stdlib.h>
#include <string.h>

/* Degrees per radian as numpy's float64 degrees() multiplies by it. */
static const double DEG = 180.0 / 3.14159265358979323846;

/* The angle (degrees) between tangents a and b, as numpy evaluates
 * degrees(arccos(clip(einsum(a, b) / (norm(a) norm(b)), -1, 1))) in
 * float64, bit for bit: einsum's three-term dot adds the first and last
 * products before the middle one (its unrolled accumulators), norm sums
 * left to right, and NaN (a zero tangent) passes the clip as np.clip lets
 * it. */
static inline double tangent_angle(const double *a, const double *b)
{
    double dot = (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1];
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    double nb = sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
    double c = dot / (na * nb);
    c = c < -1.0 ? -1.0 : (c > 1.0 ? 1.0 : c);
    return acos(c) * DEG;
}


/* The turn at a pixel between the tangents b - a and d - c of its points a
 * (k - 1), b (k), c (k + 1) and d (k + 2) along an axis, as axis_turns
 * takes it, in float32. */
static inline float turn_of(const double *a, const double *b, const double *c,
                            const double *d)
{
    double ta[3], tb[3];
    for (int j = 0; j < 3; j++) {
        ta[j] = b[j] - a[j];
        tb[j] = d[j] - c[j];
    }
    return (float)tangent_angle(ta, tb);
}

/* The turns of one axis into turn (h, w): at pixel k of a line (a row for
 * axis 1, a column for axis 0) the angle between the tangents P[k] - P[k-1]
 * and P[k+2] - P[k+1], NaN unless pixels k-1 .. k+2 are usable, rounded to
 * float32 as numpy stores it. Both axes run row by row (a column's
 * neighbours are the rows above and below), so every pass reads memory in
 * order. */
static void axis_turns(const double *p, const unsigned char *ok, Py_ssize_t h,
                       Py_ssize_t w, int axis, float *turn)
{
    const Py_ssize_t n = axis == 1 ? w : h, step = axis == 1 ? 1 : w;
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            const Py_ssize_t k = axis == 1 ? c : r, here = r * w + c;
            turn[here] = NAN;
            if (k < 1 || k + 2 >= n)
                continue;
            const Py_ssize_t i0 = here - step;
            if (!(ok[i0] && ok[here] && ok[here + step] && ok[here + 2 * step]))
                continue;
            turn[here] = turn_of(p + 3 * i0, p + 3 * here, p + 3 * (here + step),
                                 p + 3 * (here + 2 * step));
        }
    }
}

/* The excess of each turn of one axis over the turns two pixels before and
 * after it along that axis (a line's n - 1 turns, one per tangent: the last
 * pixel of a line gets 0), from axis_turns' field. */
static void axis_excess(const float *turn, Py_ssize_t h, Py_ssize_t w, int axis,
                        float *out)
{
    const Py_ssize_t n = axis == 1 ? w : h, step = axis == 1 ? 1 : w;
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        for (Py_ssize_t c = 0; c < w; c++) {
            const Py_ssize_t k = axis == 1 ? c : r, here = r * w + c;
            float v = 0.0f;
            if (k < n - 1 && !isnan(turn[here])) {
                float b = k >= 2 ? turn[here - 2 * step] : NAN;
                float f = k + 2 < n - 1 ? turn[here + 2 * step] : NAN;
                v = side_excess(turn[here], b, f);
            }
            out[here] = v;
        }
    }
}

/* The points (h, w, 3), usable (h, w) and a float32 output (h, w) of a
 * turn kernel, into a[0], a[1], a[2] (the output's element type `out_el`).
 * 0, or -1 with an exception set. */
static int turn_args(PyObject **ob, const char *fn, enum elem out_el, Arr *a,
                     Py_ssize_t *h, Py_ssize_t *w)
{
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[1], fn, "usable", E_BOOL, 0, 2, any2, &a[1]) < 0)
        return -1;
    *h = LEN(a[1], 0);
    *w = LEN(a[1], 1);
    const Py_ssize_t sp[] = {*h, *w, 3}, shw[] = {*h, *w};
    if (arr_get(ob[0], fn, "points", E_F64, 0, 3, sp, &a[0]) < 0 ||
        arr_get(ob[2], fn, "out", out_el, 1, 2, shw, &a[2]) < 0)
        return -1;
    return 0;
}

/* turn_excess(points, usable, axis, out): how much more the surface turns
 * at each pixel than two pixels to either side along `axis` (1: rows, 0:
 * columns), degrees (axis_turns, axis_excess). points float64 (h, w, 3),
 * usable bool (h, w), out float32 (h, w). */
PyObject *k_turn_excess(PyObject *self, PyObject *args)
{
    static const char *fn = "turn_excess";
    PyObject *ob[3];
    int axis;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "OOiO:turn_excess", &ob[0], &ob[1], &axis,
                          &ob[2]))
        return NULL;
    if (check_axis(fn, axis) < 0)
        return NULL;
    if (turn_args(ob, fn, E_F32, a, &h, &w) < 0)
        goto done;
    float *turn = malloc((size_t)(h * w > 0 ? h * w : 1) * sizeof(float));
    if (turn == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    const double *p = DATA(a[0], double);
    const unsigned char *ok = DATA(a[1], unsigned char);
    Py_BEGIN_ALLOW_THREADS
    axis_turns(p, ok, h, w, axis, turn);
    axis_excess(turn, h, w, axis, DATA(a[2], float));
    Py_END_ALLOW_THREADS
    free(turn);
    RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}

/* Where crease_pixels takes its points from: a points array (h * w, 3), or
 * (p NULL) a depth image, float32 or float64, and its pixels' rays, each
 * pixel's point made as Camera.points makes it (point_at on pixel_ray). */
typedef struct {
    const double *p;
    const float *z32;
    const double *z64;
    PixelRays rays;
    int planar;
    Py_ssize_t w;
} PointSource;

/* Row r's points into row (w, 3) and, into ok (w,), whether each pixel is
 * usable with a finite point. A zero depth is no depth (+inf: NaN points),
 * as segmentation.creases reads a depth image. */
static void source_row(const PointSource *s, const unsigned char *usable,
                       Py_ssize_t r, double *row, unsigned char *ok)
{
    const Py_ssize_t w = s->w;
    for (Py_ssize_t c = 0; c < w; c++) {
        const Py_ssize_t i = r * w + c;
        double *pt = row + 3 * c;
        if (s->p != NULL) {
            for (int j = 0; j < 3; j++)
                pt[j] = s->p[3 * i + j];
        } else {
            double z = s->z32 != NULL ? (double)s->z32[i] : s->z64[i];
            double org[3], dir[3];
            pixel_ray(&s->rays, r, c, org, dir);
            point_at(z == 0.0 ? INFINITY : z, org, dir, s->planar, pt);
        }
        ok[c] = usable[i] && isfinite(pt[0]) && isfinite(pt[1]) &&
                isfinite(pt[2]);
    }
}

/* Rows per band of band_turns: each band makes 3 rows beyond its own again
 * (its ring's first rows), under 5 % more points. */
#define TURN_BAND 64

/* axis_turns' fields of both axes (turn0 down the columns, turn1 along the
 * rows) and `ok` for rows r0 .. r1 - 1, from points made a row at a time
 * into a ring of the four rows a column's turn reads (k - 1 .. k + 2):
 * no (h, w, 3) points are stored. ring: 4 * w * 3 doubles, okring: 4 * w. */
static void band_turns(const PointSource *s, const unsigned char *usable,
                       Py_ssize_t h, Py_ssize_t r0, Py_ssize_t r1, double *ring,
                       unsigned char *okring, unsigned char *ok, float *turn0,
                       float *turn1)
{
    const Py_ssize_t w = s->w;
    Py_ssize_t next = r0 > 0 ? r0 - 1 : 0; /* the next row to make */
    for (Py_ssize_t k = r0; k < r1; k++) {
        for (; next <= k + 2 && next < h; next++)
            source_row(s, usable, next, ring + (next % 4) * 3 * w,
                       okring + (next % 4) * w);
        const double *p0 = ring + (k % 4) * 3 * w;
        const unsigned char *o0 = okring + (k % 4) * w;
        float *t0 = turn0 + k * w, *t1 = turn1 + k * w;
        memcpy(ok + k * w, o0, (size_t)w);
        for (Py_ssize_t c = 0; c < w; c++) {
            t1[c] = NAN;
            if (c >= 1 && c + 2 < w && o0[c - 1] && o0[c] && o0[c + 1] &&
                o0[c + 2])
                t1[c] = turn_of(p0 + 3 * (c - 1), p0 + 3 * c, p0 + 3 * (c + 1),
                                p0 + 3 * (c + 2));
        }
        if (k < 1 || k + 2 >= h) {
            for (Py_ssize_t c = 0; c < w; c++)
                t0[c] = NAN;
            continue;
        }
        const double *pm = ring + ((k - 1) % 4) * 3 * w;
        const double *p1 = ring + ((k + 1) % 4) * 3 * w;
        const double *p2 = ring + ((k + 2) % 4) * 3 * w;
        const unsigned char *om = okring + ((k - 1) % 4) * w;
        const unsigned char *o1 = okring + ((k + 1) % 4) * w;
        const unsigned char *o2 = okring + ((k + 2) % 4) * w;
        for (Py_ssize_t c = 0; c < w; c++) {
            t0[c] = NAN;
            if (om[c] && o0[c] && o1[c] && o2[c])
                t0[c] = turn_of(pm + 3 * c, p0 + 3 * c, p1 + 3 * c, p2 + 3 * c);
        }
    }
}

/* crease_pixels(source, usable, angle, out): the usable pixels with finite
 * points whose turn excess along an axis (turn_excess) exceeds `angle`
 * degrees and is a maximum along that axis: larger than the excess before
 * it, at least the one after it (OpenCV Canny's non-maximum rule; 0 past
 * the border). source: points float64 (h, w, 3), or (depth, rays, planar)
 * with depth float32 or float64 (h, w) and the pixels' rays
 * (pixel_rays_get), whose points are made as the pass reads them. usable
 * bool (h, w), out bool (h, w). `angle` is compared in float32, as numpy
 * compares a float32 array with a Python float. */
PyObject *k_crease_pixels(PyObject *self, PyObject *args)
{
    static const char *fn = "crease_pixels";
    PyObject *ob[3];
    double angle_d;
    Arr a[8] = {0};
    PyObject *ret = NULL;
    PointSource src = {0};
    if (!PyArg_ParseTuple(args, "OOdO:crease_pixels", &ob[0], &ob[1], &angle_d,
                          &ob[2]))
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[1], fn, "usable", E_BOOL, 0, 2, any2, &a[1]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t shw[] = {h, w}, sp[] = {h, w, 3};
    if (arr_get(ob[2], fn, "out", E_BOOL, 1, 2, shw, &a[2]) < 0)
        goto done;
    if (PyTuple_Check(ob[0])) {
        PyObject *z, *rays;
        if (!PyArg_ParseTuple(ob[0], "OOp:crease_pixels", &z, &rays,
                              &src.planar))
            goto done;
        if (arr_get(z, fn, "depth", E_F32, 0, 2, shw, &a[0]) == 0)
            src.z32 = DATA(a[0], float);
        else {
            PyErr_Clear();
            if (arr_get(z, fn, "depth", E_F64, 0, 2, shw, &a[0]) < 0)
                goto done;
            src.z64 = DATA(a[0], double);
        }
        if (h * w > 0 && pixel_rays_get(rays, fn, h, w, a + 3, &src.rays) < 0)
            goto done;
    } else {
        if (arr_get(ob[0], fn, "points", E_F64, 0, 3, sp, &a[0]) < 0)
            goto done;
        src.p = DATA(a[0], double);
    }
    src.w = w;
    const size_t npx = (size_t)(h * w > 0 ? h * w : 1);
    const Py_ssize_t nband = (h + TURN_BAND - 1) / TURN_BAND;
    /* ok, the turns of both axes, then the excesses (the rows' into the
     * columns' turns once those are spent) */
    unsigned char *ok = malloc(npx);
    float *turn0 = malloc(npx * sizeof(float)), *turn1 = malloc(npx * sizeof(float));
    float *ex0 = malloc(npx * sizeof(float));
    if (ok == NULL || turn0 == NULL || turn1 == NULL || ex0 == NULL) {
        free(ok), free(turn0), free(turn1), free(ex0);
        PyErr_NoMemory();
        goto done;
    }
    const unsigned char *usable = DATA(a[1], unsigned char);
    unsigned char *out = DATA(a[2], unsigned char);
    const float angle = (float)angle_d;
    int failed = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN) reduction(| : failed)
    for (Py_ssize_t b = 0; b < nband; b++) {
        /* at least one element: malloc(0) may give NULL */
        const size_t wn = (size_t)(w > 0 ? w : 1);
        double *ring = malloc(4 * 3 * wn * sizeof(double));
        unsigned char *okring = malloc(4 * wn);
        if (ring == NULL || okring == NULL)
            failed = 1;
        else {
            const Py_ssize_t r0 = b * TURN_BAND;
            const Py_ssize_t r1 = r0 + TURN_BAND < h ? r0 + TURN_BAND : h;
            band_turns(&src, usable, h, r0, r1, ring, okring, ok, turn0, turn1);
        }
        free(ring), free(okring);
    }
    if (!failed) {
        float *ex1 = turn0;
        axis_excess(turn0, h, w, 0, ex0);
        axis_excess(turn1, h, w, 1, ex1);
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
        for (Py_ssize_t r = 0; r < h; r++) {
            for (Py_ssize_t c = 0; c < w; c++) {
                const Py_ssize_t i = r * w + c;
                const float s0 = ex0[i], s1 = ex1[i];
                const float b0 = r > 0 ? ex0[i - w] : 0.0f;
                const float f0 = r + 1 < h ? ex0[i + w] : 0.0f;
                const float b1 = c > 0 ? ex1[i - 1] : 0.0f;
                const float f1 = c + 1 < w ? ex1[i + 1] : 0.0f;
                out[i] = ok[i] && ((s0 > angle && s0 > b0 && s0 >= f0) ||
                                   (s1 > angle && s1 > b1 && s1 >= f1));
            }
        }
    }
    Py_END_ALLOW_THREADS
    free(ok), free(turn0), free(turn1), free(ex0);
    if (failed) {
        PyErr_NoMemory();
        goto done;
    }
    RETURN_NONE(ret);
done:
    arr_release(a, 8);
    return ret;
}

/* The root of i, halving the path on the way (every other node points to
 * its grandparent): near-constant time per find without recursion. */
static inline int64_t find_root(int64_t *parent, int64_t i)
{
    while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    return i;
}

/* label_components(a, b, out): connected components of the undirected
 * graph on nodes 0 .. n - 1 (n = len(out)) with edges (a[k], b[k]); a, b
 * int64 (m,), out int64 (n,) gets each node's component as the smallest
 * node in it. Union by the smaller root keeps that smallest node the root,
 * so the numbering does not depend on the order of the edges. Serial: the
 * merge graph has one edge per small region. */
PyObject *k_label_components(PyObject *self, PyObject *args)
{
    static const char *fn = "label_components";
    PyObject *ob[3];
    Arr a[3] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOO:label_components", &ob[0], &ob[1],
                          &ob[2]))
        return NULL;
    const Py_ssize_t any1[] = {ANY};
    if (arr_get(ob[0], fn, "a", E_I64, 0, 1, any1, &a[0]) < 0)
        goto done;
    const Py_ssize_t m1[] = {LEN(a[0], 0)};
    if (arr_get(ob[1], fn, "b", E_I64, 0, 1, m1, &a[1]) < 0 ||
        arr_get(ob[2], fn, "out", E_I64, 1, 1, any1, &a[2]) < 0)
        goto done;
    const Py_ssize_t m = LEN(a[0], 0), n = LEN(a[2], 0);
    const int64_t *ea = DATA(a[0], int64_t), *eb = DATA(a[1], int64_t);
    int64_t *parent = DATA(a[2], int64_t);
    int bad = 0;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t k = 0; k < m; k++)
        if (ea[k] < 0 || ea[k] >= n || eb[k] < 0 || eb[k] >= n) {
            bad = 1;
            break;
        }
    if (!bad) {
        for (Py_ssize_t i = 0; i < n; i++)
            parent[i] = i;
        for (Py_ssize_t k = 0; k < m; k++) {
            int64_t ra = find_root(parent, ea[k]), rb = find_root(parent, eb[k]);
            if (ra < rb)
                parent[rb] = ra;
            else if (rb < ra)
                parent[ra] = rb;
        }
        for (Py_ssize_t i = 0; i < n; i++)
            parent[i] = find_root(parent, i);
    }
    Py_END_ALLOW_THREADS
    if (bad) {
        index_error(fn, "a`/`b");
        goto done;
    }
    RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}
