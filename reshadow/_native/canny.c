/* Jump fields of segmentation.canny_depth: the same arithmetic as the numpy
 * forms there (_pair_excess, _pixel_field), in float32, one pass per image
 * line instead of a dozen passes over the image. */
#include "native.h"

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
