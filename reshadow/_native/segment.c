/* Creases and region merging of segmentation: the surface's turn along an
 * image axis (segmentation.creases._turn_excess) and the components of the
 * small-region merge graph (segmentation.regions._merge_small), with the
 * arithmetic of the numpy forms they replace. */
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

/* _excess's rule: v less the larger of its two sides, a NaN side standing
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

/* turn_excess(points, usable, axis, out): how much more the surface turns
 * at each pixel than two pixels to either side along `axis` (1: rows, 0:
 * columns). points float64 (h, w, 3), usable bool (h, w), out float32
 * (h, w). The turn at pixel k of a line is the angle between the tangents
 * P[k] - P[k-1] and P[k+2] - P[k+1] (NaN unless pixels k-1 .. k+2 are
 * usable; rounded to float32 as numpy stores it), its excess that turn less
 * the larger of the turns at k - 2 and k + 2; the last pixel of a line is
 * 0. Each line (a row, or a column) is one task with its own turn buffer:
 * the excess needs the turns two pixels ahead. */
PyObject *k_turn_excess(PyObject *self, PyObject *args)
{
    static const char *fn = "turn_excess";
    PyObject *ob[3];
    int axis;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    int nomem = 0;
    if (!PyArg_ParseTuple(args, "OOiO:turn_excess", &ob[0], &ob[1], &axis,
                          &ob[2]))
        return NULL;
    if (axis != 0 && axis != 1) {
        PyErr_Format(PyExc_ValueError, "%s: `axis` must be 0 or 1, got %d", fn,
                     axis);
        return NULL;
    }
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[1], fn, "usable", E_BOOL, 0, 2, any2, &a[1]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[1], 0), w = LEN(a[1], 1);
    const Py_ssize_t sp[] = {h, w, 3}, shw[] = {h, w};
    if (arr_get(ob[0], fn, "points", E_F64, 0, 3, sp, &a[0]) < 0 ||
        arr_get(ob[2], fn, "out", E_F32, 1, 2, shw, &a[2]) < 0)
        goto done;
    const double *p = DATA(a[0], double);
    const unsigned char *ok = DATA(a[1], unsigned char);
    float *out = DATA(a[2], float);
    /* a line runs along `axis`: n pixels `step` apart; lines start `gap`
     * apart */
    const Py_ssize_t lines = axis == 1 ? h : w, n = axis == 1 ? w : h;
    const Py_ssize_t step = axis == 1 ? 1 : w, gap = axis == 1 ? w : 1;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel if (h * w > PAR_MIN)
    {
        float *turn = malloc((size_t)(n > 0 ? n : 1) * sizeof(float));
        if (turn == NULL) {
#pragma omp atomic write
            nomem = 1;
        }
#pragma omp for schedule(static)
        for (Py_ssize_t l = 0; l < lines; l++) {
            if (turn == NULL)
                continue;
            const Py_ssize_t base = l * gap;
            for (Py_ssize_t k = 0; k < n; k++) {
                turn[k] = NAN;
                if (k < 1 || k + 2 >= n)
                    continue;
                const Py_ssize_t i0 = base + (k - 1) * step;
                if (!(ok[i0] && ok[i0 + step] && ok[i0 + 2 * step] &&
                      ok[i0 + 3 * step]))
                    continue;
                double ta[3], tb[3];
                for (int c = 0; c < 3; c++) {
                    ta[c] = p[3 * (i0 + step) + c] - p[3 * i0 + c];
                    tb[c] = p[3 * (i0 + 3 * step) + c] -
                            p[3 * (i0 + 2 * step) + c];
                }
                turn[k] = (float)tangent_angle(ta, tb);
            }
            /* the turn field has n - 1 entries (one per tangent); the
             * last pixel of the line gets 0 */
            for (Py_ssize_t k = 0; k < n; k++) {
                float v = 0.0f;
                if (k < n - 1) {
                    float b = k >= 2 ? turn[k - 2] : NAN;
                    float f = k + 2 < n - 1 ? turn[k + 2] : NAN;
                    v = isnan(turn[k]) ? 0.0f : side_excess(turn[k], b, f);
                }
                out[base + k * step] = v;
            }
        }
        free(turn);
    }
    Py_END_ALLOW_THREADS
    if (nomem) {
        PyErr_NoMemory();
        goto done;
    }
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
