/* Creases and region merging of segmentation: the surface's turn along an
 * image axis and the creases it makes (segmentation.creases._turn_excess,
 * _crease_pixels), and the components of the small-region merge graph
 * (segmentation.regions._merge_small), with the arithmetic of the numpy
 * forms they replace. */
#include "native.h"

#include <stdlib.h>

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
            double ta[3], tb[3];
            for (int j = 0; j < 3; j++) {
                ta[j] = p[3 * here + j] - p[3 * i0 + j];
                tb[j] = p[3 * (here + 2 * step) + j] - p[3 * (here + step) + j];
            }
            turn[here] = (float)tangent_angle(ta, tb);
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

/* crease_pixels(points, usable, angle, out): the usable pixels with finite
 * points whose turn excess along an axis (turn_excess) exceeds `angle`
 * degrees and is a maximum along that axis: larger than the excess before
 * it, at least the one after it (OpenCV Canny's non-maximum rule; 0 past
 * the border). out bool (h, w). `angle` is compared in float32, as numpy
 * compares a float32 array with a Python float. */
PyObject *k_crease_pixels(PyObject *self, PyObject *args)
{
    static const char *fn = "crease_pixels";
    PyObject *ob[3];
    double angle_d;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    Py_ssize_t h, w;
    if (!PyArg_ParseTuple(args, "OOdO:crease_pixels", &ob[0], &ob[1], &angle_d,
                          &ob[2]))
        return NULL;
    if (turn_args(ob, fn, E_BOOL, a, &h, &w) < 0)
        goto done;
    const size_t npx = (size_t)(h * w > 0 ? h * w : 1);
    /* usable with finite points; the turns, then the excesses, per axis */
    unsigned char *ok = malloc(npx);
    float *turn = malloc(npx * sizeof(float));
    float *ex0 = malloc(npx * sizeof(float)), *ex1 = malloc(npx * sizeof(float));
    if (ok == NULL || turn == NULL || ex0 == NULL || ex1 == NULL) {
        free(ok), free(turn), free(ex0), free(ex1);
        PyErr_NoMemory();
        goto done;
    }
    const double *p = DATA(a[0], double);
    const unsigned char *usable = DATA(a[1], unsigned char);
    unsigned char *out = DATA(a[2], unsigned char);
    const float angle = (float)angle_d;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t i = 0; i < h * w; i++)
        ok[i] = usable[i] && isfinite(p[3 * i]) && isfinite(p[3 * i + 1]) &&
                isfinite(p[3 * i + 2]);
    axis_turns(p, ok, h, w, 0, turn);
    axis_excess(turn, h, w, 0, ex0);
    axis_turns(p, ok, h, w, 1, turn);
    axis_excess(turn, h, w, 1, ex1);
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
    Py_END_ALLOW_THREADS
    free(ok), free(turn), free(ex0), free(ex1);
    RETURN_NONE(ret);
done:
    arr_release(a, 3);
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
