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

/* largest_jump(ld) -> float: the largest pair excess (pair_excess's rule)
 * over both axes of the log depth ld (float32 (rows, n), NaN where no
 * depth), at least 0. The differences are made as numpy makes them
 * (float32 ld[k + 1] - ld[k]), a row at a time: no difference or excess
 * array of the image is made. */
PyObject *k_largest_jump(PyObject *self, PyObject *args)
{
    static const char *fn = "largest_jump";
    PyObject *ob;
    Arr a[1] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "O:largest_jump", &ob))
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
                dx[k] = row[k + 1] - row[k];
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
                float av = nx[c] - row[c];
                float b = r > 0 ? row[c] - row[c - n] : NAN;
                float f = r + 2 < rows ? nx[c + n] - nx[c] : NAN;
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

/* Union-find root of run i, halving the path on the way. */
static Py_ssize_t run_root(Py_ssize_t *parent, Py_ssize_t i)
{
    while (parent[i] != i) {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    return i;
}

/* several_components(valid, connectivity) -> bool: whether the True pixels
 * of valid (h, w) form more than one 4- or 8-connected component. Each
 * row's runs of True pixels are the nodes, joined where runs of adjacent
 * rows touch: the memory is the runs', not a label per pixel. */
PyObject *k_several_components(PyObject *self, PyObject *args)
{
    static const char *fn = "several_components";
    PyObject *ob;
    int connectivity;
    Arr a[1] = {0};
    PyObject *ret = NULL;
    Py_ssize_t *c0 = NULL, *c1 = NULL, *first = NULL, *parent = NULL;
    if (!PyArg_ParseTuple(args, "Oi:several_components", &ob, &connectivity))
        return NULL;
    if (check_connectivity(fn, connectivity) < 0)
        return NULL;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob, fn, "valid", E_BOOL, 0, 2, any2, &a[0]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const unsigned char *v = DATA(a[0], unsigned char);
    /* Runs: at most (w + 1) / 2 a row */
    Py_ssize_t cap = 1024, nrun = 0;
    c0 = malloc(cap * sizeof *c0);
    c1 = malloc(cap * sizeof *c1);
    first = malloc((h + 1) * sizeof *first);
    if (c0 == NULL || c1 == NULL || first == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t r = 0; r < h; r++) {
        first[r] = nrun;
        const unsigned char *row = v + r * w;
        for (Py_ssize_t c = 0; c < w;) {
            if (!row[c]) {
                c++;
                continue;
            }
            Py_ssize_t e = c;
            while (e < w && row[e])
                e++;
            if (nrun == cap) {
                cap *= 2;
                Py_ssize_t *n0 = realloc(c0, cap * sizeof *c0);
                if (n0 != NULL)
                    c0 = n0;
                Py_ssize_t *n1 = realloc(c1, cap * sizeof *c1);
                if (n1 != NULL)
                    c1 = n1;
                if (n0 == NULL || n1 == NULL) {
                    PyErr_NoMemory();
                    goto done;
                }
            }
            c0[nrun] = c;
            c1[nrun] = e; /* half-open [c, e) */
            nrun++;
            c = e;
        }
    }
    first[h] = nrun;
    parent = malloc((nrun > 0 ? nrun : 1) * sizeof *parent);
    if (parent == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t i = 0; i < nrun; i++)
        parent[i] = i;
    /* 8-connected runs also touch at a corner: one column of slack */
    const Py_ssize_t slack = connectivity == 8 ? 1 : 0;
    Py_ssize_t groups = nrun;
    for (Py_ssize_t r = 1; r < h; r++) {
        Py_ssize_t i = first[r - 1], j = first[r];
        const Py_ssize_t ie = first[r], je = first[r + 1];
        while (i < ie && j < je) {
            if (c0[i] < c1[j] + slack && c0[j] < c1[i] + slack) {
                Py_ssize_t ri = run_root(parent, i), rj = run_root(parent, j);
                if (ri != rj) {
                    parent[ri] = rj;
                    groups--;
                }
            }
            /* the run that ends first meets no later run of the other row */
            if (c1[i] < c1[j])
                i++;
            else
                j++;
        }
    }
    ret = PyBool_FromLong(groups > 1);
done:
    free(c0);
    free(c1);
    free(first);
    free(parent);
    arr_release(a, 1);
    return ret;
}
