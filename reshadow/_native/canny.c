/* Jump fields of segmentation.canny_depth: the same arithmetic as the numpy
 * forms there (_pair_excess, _pixel_field), in float32, one pass per image
 * line instead of a dozen passes over the image. */
#include "native.h"

#include <string.h>

/* abs(x) of the opposite-sign rule: a neighbour whose slope has the
 * opposite sign of a is no slope (0); NaN stays NaN. */
static inline float side_slope(float x, float a)
{
    return x * a < 0.0f ? 0.0f : fabsf(x);
}

/* pair_excess(d, axis, out): out[r, k] = |d[r, k]| less the same-direction
 * slopes beside it along `axis` (1: the row, 0: the column); d and out
 * float32 (rows, n). A missing side stands in as the other; both missing
 * count as 0; a NaN excess is 0. Both axes run row by row (the column's
 * neighbours are the rows above and below), so every pass reads memory in
 * order. */
PyObject *k_pair_excess(PyObject *self, PyObject *args)
{
    static const char *fn = "pair_excess";
    PyObject *ob[2];
    int axis;
    Arr a[2] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OiO:pair_excess", &ob[0], &axis, &ob[1]))
        return NULL;
    if (check_axis(fn, axis) < 0)
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[0], fn, "d", E_F32, 0, 2, any2, &a[0]) < 0)
        goto done;
    const Py_ssize_t rows = LEN(a[0], 0), n = LEN(a[0], 1);
    const Py_ssize_t shape[] = {rows, n};
    if (arr_get(ob[1], fn, "out", E_F32, 1, 2, shape, &a[1]) < 0)
        goto done;
    const float *d = DATA(a[0], float);
    float *out = DATA(a[1], float);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (rows * n > PAR_MIN)
    for (Py_ssize_t r = 0; r < rows; r++) {
        const float *dr = d + r * n;
        float *o = out + r * n;
        /* the neighbours along the axis: the next element, or the next row */
        const Py_ssize_t step = axis == 1 ? 1 : n;
        for (Py_ssize_t k = 0; k < n; k++) {
            const Py_ssize_t at = axis == 1 ? k : r, len = axis == 1 ? n : rows;
            float av = dr[k];
            float b = at > 0 ? dr[k - step] : NAN;
            float f = at + 1 < len ? dr[k + step] : NAN;
            b = side_slope(b, av);
            f = side_slope(f, av);
            o[k] = side_excess(fabsf(av), b, f);
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 2);
    return ret;
}

/* pixel_field(d, ex, axis, out): per pixel, the larger (in magnitude)
 * signed excess of the two pairs along `axis` it ends (pairs k - 1 and k);
 * d and ex float32 (rows, n), out float32 (rows, n + 1) for axis 1 or
 * (rows + 1, n) for axis 0. An excess is signed as its difference (a NaN
 * difference counts as +0); ties keep pair k. */
static inline float signed_excess(const float *d, const float *ex, Py_ssize_t i)
{
    if (!(ex[i] > 0.0f))
        return 0.0f;
    return copysignf(ex[i], isnan(d[i]) ? 0.0f : d[i]);
}

/* The same of one pair: excess e, difference d. */
static inline float signed_excess1(float d, float e)
{
    if (!(e > 0.0f))
        return 0.0f;
    return copysignf(e, isnan(d) ? 0.0f : d);
}

PyObject *k_pixel_field(PyObject *self, PyObject *args)
{
    static const char *fn = "pixel_field";
    PyObject *ob[3];
    int axis;
    Arr a[3] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOiO:pixel_field", &ob[0], &ob[1], &axis,
                          &ob[2]))
        return NULL;
    if (check_axis(fn, axis) < 0)
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[1], fn, "ex", E_F32, 0, 2, any2, &a[1]) < 0)
        goto done;
    const Py_ssize_t rows = LEN(a[1], 0), n = LEN(a[1], 1);
    const Py_ssize_t shape[] = {rows, n};
    const Py_ssize_t wide[] = {rows + (axis == 0), n + (axis == 1)};
    if (arr_get(ob[0], fn, "d", E_F32, 0, 2, shape, &a[0]) < 0 ||
        arr_get(ob[2], fn, "out", E_F32, 1, 2, wide, &a[2]) < 0)
        goto done;
    const float *d = DATA(a[0], float), *ex = DATA(a[1], float);
    float *out = DATA(a[2], float);
    Py_BEGIN_ALLOW_THREADS
    const Py_ssize_t orows = wide[0], on = wide[1];
#pragma omp parallel for schedule(static) if (orows * on > PAR_MIN)
    for (Py_ssize_t r = 0; r < orows; r++) {
        float *o = out + r * on;
        for (Py_ssize_t c = 0; c < on; c++) {
            /* pair k starts at the pixel, pair k - 1 ends there */
            const Py_ssize_t k = axis == 1 ? c : r, len = axis == 1 ? n : rows;
            const Py_ssize_t here = r * n + c;
            const Py_ssize_t before = axis == 1 ? here - 1 : here - n;
            float hi = k < len ? signed_excess(d, ex, here) : 0.0f;
            float lo = k > 0 ? signed_excess(d, ex, before) : 0.0f;
            o[c] = fabsf(hi) >= fabsf(lo) ? hi : lo;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 3);
    return ret;
}

/* The pair excess at pair k of a line whose differences are d(k) (NaN
 * outside 0 .. len - 1): pair_excess's rule. */
#define PAIR_EXCESS(dk, db, df) \
    side_excess(fabsf(dk), side_slope(db, dk), side_slope(df, dk))

/* The gradient image Canny reads: scaled and rounded half to even (np.rint
 * in the default rounding mode), clipped into int16. */
static inline int16_t to_int16(float g, float scale)
{
    float v = rintf(g * scale);
    v = v < -32767.0f ? -32767.0f : (v > 32767.0f ? 32767.0f : v);
    return (int16_t)v;
}

/* The log depth ld (float32 (rows, n), at least 2 x 2) of a kernel of
 * both axes' pairs, and the excesses (rows, n - 1) and (rows - 1, n) into
 * a[1], a[2] (written when `out`). 0, or -1 with an exception set. */
static int pair_fields_get(PyObject **ob, const char *fn, int out, Arr *a,
                           Py_ssize_t *rows, Py_ssize_t *n)
{
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[0], fn, "ld", E_F32, 0, 2, any2, &a[0]) < 0)
        return -1;
    *rows = LEN(a[0], 0);
    *n = LEN(a[0], 1);
    if (*rows < 2 || *n < 2) {
        PyErr_Format(PyExc_ValueError, "%s: `ld` is %zd x %zd, at least 2 x 2",
                     fn, *rows, *n);
        return -1;
    }
    const Py_ssize_t sx[] = {*rows, *n - 1}, sy[] = {*rows - 1, *n};
    if (arr_get(ob[1], fn, "ex", E_F32, out, 2, sx, &a[1]) < 0 ||
        arr_get(ob[2], fn, "ey", E_F32, out, 2, sy, &a[2]) < 0)
        return -1;
    return 0;
}

/* jump_fields(ld, scale, ex, ey, gx, gy): from log depth ld (float32
 * (rows, n), NaN where no depth), the pair excesses ex (rows, n - 1) along
 * the rows and ey (rows - 1, n) down the columns (pair_excess of numpy's
 * float32 differences), and the per-pixel fields pixel_field gives, times
 * scale, as Canny's int16 gradients gx, gy (rows, n): the values of those
 * passes and of the numpy rounding, without the difference and field
 * arrays. Two passes: the excesses, then the fields that read them. */
PyObject *k_jump_fields(PyObject *self, PyObject *args)
{
    static const char *fn = "jump_fields";
    PyObject *ob[5];
    float scale;
    Arr a[5] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OfOOOO:jump_fields", &ob[0], &scale, &ob[1],
                          &ob[2], &ob[3], &ob[4]))
        return NULL;
    Py_ssize_t rows, n;
    if (pair_fields_get(ob, fn, 1, a, &rows, &n) < 0)
        goto done;
    const Py_ssize_t sg[] = {rows, n};
    if (arr_get(ob[3], fn, "gx", E_I16, 1, 2, sg, &a[3]) < 0 ||
        arr_get(ob[4], fn, "gy", E_I16, 1, 2, sg, &a[4]) < 0)
        goto done;
    const float *ld = DATA(a[0], float);
    float *ex = DATA(a[1], float), *ey = DATA(a[2], float);
    int16_t *gx = DATA(a[3], int16_t), *gy = DATA(a[4], int16_t);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel if (rows * n > PAR_MIN)
    {
#pragma omp for schedule(static)
        for (Py_ssize_t r = 0; r < rows; r++) {
            const float *l = ld + r * n;
            float *o = ex + r * (n - 1);
            float prev = NAN, cur = l[1] - l[0];
            for (Py_ssize_t k = 0; k + 1 < n; k++) {
                float next = k + 2 < n ? l[k + 2] - l[k + 1] : NAN;
                o[k] = PAIR_EXCESS(cur, prev, next);
                prev = cur;
                cur = next;
            }
            if (r + 1 >= rows)
                continue;
            float *oy = ey + r * n;
            for (Py_ssize_t c = 0; c < n; c++) {
                float dk = l[c + n] - l[c];
                float db = r > 0 ? l[c] - l[c - n] : NAN;
                float df = r + 2 < rows ? l[c + 2 * n] - l[c + n] : NAN;
                oy[c] = PAIR_EXCESS(dk, db, df);
            }
        }
#pragma omp for schedule(static)
        for (Py_ssize_t r = 0; r < rows; r++) {
            const float *l = ld + r * n;
            const float *e = ex + r * (n - 1);
            int16_t *g = gx + r * n;
            float lo = 0.0f;
            for (Py_ssize_t c = 0; c < n; c++) {
                /* pair c starts at the pixel, pair c - 1 ends there */
                float hi = c + 1 < n ? signed_excess1(l[c + 1] - l[c], e[c])
                                     : 0.0f;
                g[c] = to_int16(fabsf(hi) >= fabsf(lo) ? hi : lo, scale);
                lo = hi;
            }
            g = gy + r * n;
            for (Py_ssize_t c = 0; c < n; c++) {
                float hi = r + 1 < rows
                               ? signed_excess1(l[c + n] - l[c], ey[r * n + c])
                               : 0.0f;
                float lo = r > 0 ? signed_excess1(l[c] - l[c - n],
                                                  ey[(r - 1) * n + c])
                                 : 0.0f;
                g[c] = to_int16(fabsf(hi) >= fabsf(lo) ? hi : lo, scale);
            }
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 5);
    return ret;
}

/* One jump pair (p, q) of near_far: the nearer end occluding, the other
 * occluded (a NaN depth compares false: q's side is the near one). */
static inline void mark_pair(const float *ld, Py_ssize_t p, Py_ssize_t q,
                             unsigned char *occluding, unsigned char *occluded)
{
    if (ld[p] <= ld[q]) {
        occluding[p] = 1;
        occluded[q] = 1;
    } else {
        occluded[p] = 1;
        occluding[q] = 1;
    }
}

/* near_far(ld, ex, ey, edges, valid, strong, occluding, occluded): the
 * near and far sides of segmentation.canny_depth._Jumps' jumps. Each edge
 * pixel pairs with the 4-neighbour across its largest excess (right, left,
 * down, up; the first of equals; none when it is not above 0), and every
 * pair whose excess reaches `strong` is a jump too; of each pair the end
 * with the smaller log depth ld is occluding, the other occluded. Then a
 * pixel both ways is occluding, both keep valid pixels only, and an edge
 * pixel with no pair is occluding. ld, edges, valid, the outputs (rows, n);
 * ex (rows, n - 1), ey (rows - 1, n). One serial pass: every write sets a
 * flag, so the order of the pairs does not matter. */
PyObject *k_near_far(PyObject *self, PyObject *args)
{
    static const char *fn = "near_far";
    PyObject *ob[7];
    double strong; /* compared in float64, as numpy compares float32 with it */
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOdOO:near_far", &ob[0], &ob[1], &ob[2],
                          &ob[3], &ob[4], &strong, &ob[5], &ob[6]))
        return NULL;
    Py_ssize_t rows, n;
    if (pair_fields_get(ob, fn, 0, a, &rows, &n) < 0)
        goto done;
    const Py_ssize_t sg[] = {rows, n};
    if (arr_get(ob[3], fn, "edges", E_BOOL, 0, 2, sg, &a[3]) < 0 ||
        arr_get(ob[4], fn, "valid", E_BOOL, 0, 2, sg, &a[4]) < 0 ||
        arr_get(ob[5], fn, "occluding", E_BOOL, 1, 2, sg, &a[5]) < 0 ||
        arr_get(ob[6], fn, "occluded", E_BOOL, 1, 2, sg, &a[6]) < 0)
        goto done;
    const float *ld = DATA(a[0], float), *ex = DATA(a[1], float);
    const float *ey = DATA(a[2], float);
    const unsigned char *edges = DATA(a[3], unsigned char);
    const unsigned char *valid = DATA(a[4], unsigned char);
    unsigned char *ing = DATA(a[5], unsigned char);
    unsigned char *ed = DATA(a[6], unsigned char);
    Py_BEGIN_ALLOW_THREADS
    memset(ing, 0, (size_t)(rows * n));
    memset(ed, 0, (size_t)(rows * n));
    for (Py_ssize_t r = 0; r < rows; r++) {
        for (Py_ssize_t c = 0; c < n; c++) {
            const Py_ssize_t p = r * n + c;
            if (c + 1 < n && (double)ex[r * (n - 1) + c] >= strong)
                mark_pair(ld, p, p + 1, ing, ed);
            if (r + 1 < rows && (double)ey[p] >= strong)
                mark_pair(ld, p, p + n, ing, ed);
            if (!edges[p])
                continue;
            /* right, left, down, up; a missing pair counts 0 */
            float cand[4] = {c + 1 < n ? ex[r * (n - 1) + c] : 0.0f,
                             c > 0 ? ex[r * (n - 1) + c - 1] : 0.0f,
                             r + 1 < rows ? ey[p] : 0.0f,
                             r > 0 ? ey[p - n] : 0.0f};
            const Py_ssize_t step[4] = {1, -1, n, -n};
            int k = 0;
            for (int m = 1; m < 4; m++)
                if (cand[m] > cand[k])
                    k = m;
            if (cand[k] > 0.0f)
                mark_pair(ld, p, p + step[k], ing, ed);
        }
    }
    for (Py_ssize_t p = 0; p < rows * n; p++) {
        const unsigned char far = ed[p] && !ing[p] && valid[p];
        /* an edge pixel on neither side of a pair is occluding */
        ing[p] = valid[p] && (ing[p] || (edges[p] && !far));
        ed[p] = far;
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* The difference hi - lo of two log depths as numpy's float32 subtraction
 * makes it; with `plain` (the log of the depth itself, not _log_depth's)
 * NaN where either is not finite: the log of no depth (NaN or +inf), of 0
 * or of a negative depth. */
static inline float ld_diff(float hi, float lo, int plain)
{
    if (plain && !(isfinite(hi) && isfinite(lo)))
        return NAN;
    return hi - lo;
}

/* largest_jump(ld, plain=False) -> float: the largest pair excess
 * (pair_excess's rule) over both axes of the log depth ld (float32 (rows,
 * n), NaN where no depth; with `plain`, the log of the depth itself, not
 * finite where no depth: no mask pass), at least 0. The differences are made as numpy makes them (float32
 * ld[k + 1] - ld[k]), a row at a time: no difference or excess array of
 * the image is made. */
PyObject *k_largest_jump(PyObject *self, PyObject *args)
{
    static const char *fn = "largest_jump";
    PyObject *ob;
    Arr a[1] = {0};
    PyObject *ret = NULL;
    int plain = 0;
    if (!PyArg_ParseTuple(args, "O|p:largest_jump", &ob, &plain))
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob, fn, "ld", E_F32, 0, 2, any2, &a[0]) < 0)
        goto done;
    const Py_ssize_t rows = LEN(a[0], 0), n = LEN(a[0], 1);
    const float *ld = DATA(a[0], float);
    float best = 0.0f;
    int nomem = 0;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel reduction(max : best) reduction(| : nomem) if (rows * n > PAR_MIN)
    {
        /* One row's horizontal differences, per thread */
        float *dx = malloc((n > 1 ? n - 1 : 1) * sizeof *dx);
        if (dx == NULL)
            nomem = 1;
#pragma omp for schedule(static)
        for (Py_ssize_t r = 0; r < rows; r++) {
            if (dx == NULL)
                continue;
            const float *row = ld + r * n;
            for (Py_ssize_t k = 0; k + 1 < n; k++)
                dx[k] = ld_diff(row[k + 1], row[k], plain);
            for (Py_ssize_t k = 0; k + 1 < n; k++) {
                float av = dx[k];
                float b = k > 0 ? dx[k - 1] : NAN;
                float f = k + 2 < n ? dx[k + 1] : NAN;
                float e = side_excess(fabsf(av), side_slope(b, av),
                                      side_slope(f, av));
                if (e > best)
                    best = e;
            }
            /* Vertical pair r (rows r, r + 1) between pairs r - 1 and r + 1 */
            if (r + 1 >= rows)
                continue;
            const float *nx = row + n;
            for (Py_ssize_t c = 0; c < n; c++) {
                float av = ld_diff(nx[c], row[c], plain);
                float b = r > 0 ? ld_diff(row[c], row[c - n], plain) : NAN;
                float f = r + 2 < rows ? ld_diff(nx[c + n], nx[c], plain) : NAN;
                float e = side_excess(fabsf(av), side_slope(b, av),
                                      side_slope(f, av));
                if (e > best)
                    best = e;
            }
        }
        free(dx);
    }
    Py_END_ALLOW_THREADS
    if (nomem) {
        PyErr_NoMemory();
        goto done;
    }
    ret = PyFloat_FromDouble((double)best);
done:
    arr_release(a, 1);
    return ret;
}

