/* Kernels of the subsampled receiver pass and of depth downsampling:
 * upsample_fraction (reshadow.shadows.backends.raycast), block_depth
 * (reshadow.shadows.geometry.downsample_depth), and range_edges, the
 * shadow-edge pixels the antialiasing pass refines
 * (reshadow.shadows.antialias). */
#include "native.h"

/* (k0, k1, t): the samples around pixel i and i's weight towards k1. */
static inline void cell(const int64_t *samples, Py_ssize_t n, int64_t step,
                        int64_t i, int64_t *k0, int64_t *k1, double *t)
{
    if (n > 1) {
        int64_t k = i / step; /* i >= 0, step >= 1: floor division */
        *k0 = n - 2 < k ? n - 2 : k;
        *k1 = *k0 + 1;
    } else {
        *k0 = *k1 = 0;
    }
    int64_t span = samples[*k1] - samples[*k0];
    *t = span > 0 ? (double)(i - samples[*k0]) / (double)span : 0.0;
}

/* (sample row, sample column, bilinear weight) of corner k of a cell. */
static inline double corner(int k, int64_t i0, int64_t i1, int64_t j0,
                            int64_t j1, double ty, double tx, int64_t *ia,
                            int64_t *jb)
{
    int a = k / 2, b = k % 2;
    double wy = a == 0 ? 1.0 - ty : ty;
    double wx = b == 0 ? 1.0 - tx : tx;
    *ia = a == 0 ? i0 : i1;
    *jb = b == 0 ? j0 : j1;
    return wy * wx;
}

/* |depth[q] - depth[p]| in the depth's own precision (float32 depths
 * subtract in float32), and depth[p] as a double. */
static inline double depth_at(const void *depth, int f32, Py_ssize_t p)
{
    return f32 ? (double)((const float *)depth)[p]
               : ((const double *)depth)[p];
}

static inline double depth_gap(const void *depth, int f32, Py_ssize_t q,
                               Py_ssize_t p)
{
    if (f32) {
        const float *z = depth;
        return (double)fabsf(z[q] - z[p]);
    }
    const double *z = depth;
    return fabs(z[q] - z[p]);
}

static int check_samples(const Arr *a, const char *fn, const char *name,
                         Py_ssize_t n)
{
    const int64_t *s = DATA(*a, int64_t);
    Py_ssize_t len = LEN(*a, 0);
    if (len < 1) {
        PyErr_Format(PyExc_ValueError, "%s: `%s` must not be empty", fn, name);
        return -1;
    }
    for (Py_ssize_t k = 0; k < len; k++)
        if (s[k] < 0 || s[k] >= n) {
            PyErr_Format(PyExc_IndexError,
                         "%s: `%s` holds an index out of range(%zd)", fn, name,
                         n);
            return -1;
        }
    return 0;
}

/* upsample_fraction(depth, ys, xs, step, coarse, depth_rel, spread, out,
 * need, todo): depth float32 or float64 (h, w), ys and xs int64 sample
 * indices, coarse float64 (L, ys.size, xs.size), out float32 (L, h, w),
 * need bool (h, w), todo bool (h, w) or (0, 0) for every pixel. The Python
 * entry point documents the rule. */
PyObject *k_upsample_fraction(PyObject *self, PyObject *args)
{
    static const char *fn = "upsample_fraction";
    PyObject *ob[7];
    long long step_in;
    double depth_rel, spread;
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOLOddOOO:upsample_fraction", &ob[0], &ob[1],
                          &ob[2], &step_in, &ob[3], &depth_rel, &spread,
                          &ob[4], &ob[5], &ob[6]))
        return NULL;
    if (step_in < 1) {
        PyErr_Format(PyExc_ValueError, "%s: `step` must be >= 1, got %lld", fn,
                     step_in);
        return NULL;
    }
    const int64_t step = (int64_t)step_in;
    const Py_ssize_t any1[] = {ANY}, any2[] = {ANY, ANY};
    /* float32 or float64 depth: the test subtracts in its precision */
    int f32 = 0;
    if (arr_get(ob[0], fn, "depth", E_F64, 0, 2, any2, &a[0]) < 0) {
        if (!PyErr_ExceptionMatches(PyExc_TypeError))
            goto done;
        PyErr_Clear();
        if (arr_get(ob[0], fn, "depth", E_F32, 0, 2, any2, &a[0]) < 0) {
            if (PyErr_ExceptionMatches(PyExc_TypeError)) {
                PyErr_Clear();
                PyErr_Format(PyExc_TypeError,
                             "%s: `depth` must be float32 or float64", fn);
            }
            goto done;
        }
        f32 = 1;
    }
    const Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    if (arr_get(ob[1], fn, "ys", E_I64, 0, 1, any1, &a[1]) < 0 ||
        arr_get(ob[2], fn, "xs", E_I64, 0, 1, any1, &a[2]) < 0)
        goto done;
    const Py_ssize_t ny = LEN(a[1], 0), nx = LEN(a[2], 0);
    const Py_ssize_t cshape[] = {ANY, ny, nx};
    if (arr_get(ob[3], fn, "coarse", E_F64, 0, 3, cshape, &a[3]) < 0)
        goto done;
    const Py_ssize_t nl = LEN(a[3], 0);
    const Py_ssize_t oshape[] = {nl, h, w}, nshape[] = {h, w};
    if (arr_get(ob[4], fn, "out", E_F32, 1, 3, oshape, &a[4]) < 0 ||
        arr_get(ob[5], fn, "need", E_BOOL, 1, 2, nshape, &a[5]) < 0)
        goto done;
    /* todo: the pixels to compute, or no rows for all of them */
    const Py_ssize_t any2b[] = {ANY, ANY};
    if (arr_get(ob[6], fn, "todo", E_BOOL, 0, 2, any2b, &a[6]) < 0)
        goto done;
    const int all = LEN(a[6], 0) == 0;
    if (!all && (LEN(a[6], 0) != h || LEN(a[6], 1) != w)) {
        PyErr_Format(PyExc_ValueError, "%s: `todo` must have shape (%zd, %zd)",
                     fn, h, w);
        goto done;
    }
    if (h > 0 && w > 0 &&
        (check_samples(&a[1], fn, "ys", h) < 0 ||
         check_samples(&a[2], fn, "xs", w) < 0))
        goto done;
    const void *depth = a[0].view.buf;
    const int64_t *ys = DATA(a[1], int64_t), *xs = DATA(a[2], int64_t);
    const double *coarse = DATA(a[3], double);
    float *out = DATA(a[4], float);
    unsigned char *need = DATA(a[5], unsigned char);
    /* May be `need` itself: each pixel's entry is read before it is
     * written */
    const unsigned char *todo = all ? NULL : DATA(a[6], unsigned char);
    const Py_ssize_t plane = h * w, cplane = ny * nx;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        int64_t i0, i1;
        double ty;
        cell(ys, ny, step, r, &i0, &i1, &ty);
        for (Py_ssize_t c = 0; c < w; c++) {
            const Py_ssize_t p = r * w + c;
            if (todo != NULL && !todo[p])
                continue;
            need[p] = 0;
            const double d = depth_at(depth, f32, p);
            if (!isfinite(d)) {
                for (Py_ssize_t li = 0; li < nl; li++)
                    out[li * plane + p] = NAN;
                continue;
            }
            int64_t j0, j1, ia, jb;
            double tx;
            cell(xs, nx, step, c, &j0, &j1, &tx);
            int ok = 1;
            for (int k = 0; k < 4; k++) {
                double wgt = corner(k, i0, i1, j0, j1, ty, tx, &ia, &jb);
                if (wgt == 0.0)
                    continue;
                int64_t dy = ys[ia] - r, dx = xs[jb] - c;
                dy = dy < 0 ? -dy : dy;
                dx = dx < 0 ? -dx : dx;
                const int64_t sep = dx > dy ? dx : dy;
                /* a sample without depth (inf - d) fails the test */
                const double gap = depth_gap(depth, f32, ys[ia] * w + xs[jb], p);
                if (!(gap <= depth_rel * (double)sep * d))
                    ok = 0;
            }
            if (ok) {
                for (Py_ssize_t li = 0; li < nl; li++) {
                    double lo = INFINITY, hi = -INFINITY, acc = 0.0;
                    for (int k = 0; k < 4; k++) {
                        double wgt = corner(k, i0, i1, j0, j1, ty, tx, &ia, &jb);
                        if (wgt != 0.0) {
                            double f = coarse[li * cplane + ia * nx + jb];
                            /* Python's min and max (NaN handling included) */
                            lo = f < lo ? f : lo;
                            hi = pymax(hi, f);
                            acc += wgt * f;
                        }
                    }
                    if (!(hi - lo <= spread)) {
                        ok = 0;
                        break;
                    }
                    out[li * plane + p] = (float)acc;
                }
            }
            need[p] = !ok;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* block_depth(z, f, labels, out, lab): z float32 (h, w), labels int64
 * (h, w) or empty (0, 0), out float32 (hh, ww), lab int64 (hh, ww). The
 * Python entry point documents the rule. */
PyObject *k_block_depth(PyObject *self, PyObject *args)
{
    static const char *fn = "block_depth";
    PyObject *ob[4];
    long long f_in;
    Arr a[4] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OLOOO:block_depth", &ob[0], &f_in, &ob[1],
                          &ob[2], &ob[3]))
        return NULL;
    if (f_in < 1) {
        PyErr_Format(PyExc_ValueError, "%s: `f` must be >= 1, got %lld", fn,
                     f_in);
        return NULL;
    }
    const Py_ssize_t f = (Py_ssize_t)f_in;
    const Py_ssize_t any2[] = {ANY, ANY};
    if (arr_get(ob[0], fn, "z", E_F32, 0, 2, any2, &a[0]) < 0 ||
        arr_get(ob[1], fn, "labels", E_I64, 0, 2, any2, &a[1]) < 0)
        goto done;
    const Py_ssize_t h = LEN(a[0], 0), w = LEN(a[0], 1);
    const int use_labels = LEN(a[1], 0) * LEN(a[1], 1) > 0;
    if (use_labels && (arr_dim(&a[1], fn, "labels", 0, h) < 0 ||
                       arr_dim(&a[1], fn, "labels", 1, w) < 0))
        goto done;
    if (arr_get(ob[2], fn, "out", E_F32, 1, 2, any2, &a[2]) < 0)
        goto done;
    const Py_ssize_t hh = LEN(a[2], 0), ww = LEN(a[2], 1);
    const Py_ssize_t bshape[] = {hh, ww};
    if (arr_get(ob[3], fn, "lab", E_I64, 1, 2, bshape, &a[3]) < 0)
        goto done;
    const float *z = DATA(a[0], float);
    const int64_t *labels = DATA(a[1], int64_t);
    float *out = DATA(a[2], float);
    int64_t *lab = DATA(a[3], int64_t);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (hh * ww * f * f > PAR_MIN)
    for (Py_ssize_t bi = 0; bi < hh; bi++) {
        for (Py_ssize_t bj = 0; bj < ww; bj++) {
            /* nearest pixel: the first minimum in the block's row-major
             * order */
            Py_ssize_t n = 0, by = -1, bx = -1;
            double best = INFINITY;
            for (Py_ssize_t dy = 0; dy < f; dy++) {
                const Py_ssize_t y = bi * f + dy;
                for (Py_ssize_t dx = 0; dx < f; dx++) {
                    const Py_ssize_t x = bj * f + dx;
                    if (y < h && x < w && z[y * w + x] < INFINITY) {
                        n++;
                        if (z[y * w + x] < best) {
                            best = z[y * w + x];
                            by = y;
                            bx = x;
                        }
                    }
                }
            }
            if (by < 0) { /* no depth: the block's first pixel's label */
                by = bi * f;
                bx = bj * f;
            }
            int64_t lb = 0;
            if (use_labels && by < h && bx < w)
                lb = labels[by * w + bx];
            lab[bi * ww + bj] = lb;
            Py_ssize_t cnt = 0;
            double inv = 0.0;
            for (Py_ssize_t dy = 0; dy < f; dy++) {
                const Py_ssize_t y = bi * f + dy;
                for (Py_ssize_t dx = 0; dx < f; dx++) {
                    const Py_ssize_t x = bj * f + dx;
                    if (y < h && x < w && z[y * w + x] < INFINITY) {
                        if (!use_labels || labels[y * w + x] == lb) {
                            cnt++;
                            /* float32 reciprocals as the numpy form takes */
                            inv += (double)(1.0f / z[y * w + x]);
                        }
                    }
                }
            }
            if (2 * n >= f * f && cnt > 0)
                out[bi * ww + bj] = (float)((double)cnt / inv);
            else
                out[bi * ww + bj] = INFINITY;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 4);
    return ret;
}

/* range_edges(fractions, jump, edges): fractions float32 (L, h, w), not
 * finite where there is no value; edges bool (h, w): some layer has a
 * value at the pixel and the largest less the smallest of its values over
 * the pixel's 3 x 3 neighbourhood (within the image) exceeds jump, all in
 * float32: reshadow.shadows.antialias.edge_pixels' numpy form, bit for
 * bit, in one pass. */
PyObject *k_range_edges(PyObject *self, PyObject *args)
{
    static const char *fn = "range_edges";
    PyObject *ob[2];
    double jump;
    Arr a[2] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OdO:range_edges", &ob[0], &jump, &ob[1]))
        return NULL;
    const Py_ssize_t s3[] = {ANY, ANY, ANY};
    if (arr_get(ob[0], fn, "fractions", E_F32, 0, 3, s3, &a[0]) < 0)
        goto done;
    const Py_ssize_t nl = LEN(a[0], 0), h = LEN(a[0], 1), w = LEN(a[0], 2);
    const Py_ssize_t s2[] = {h, w};
    if (arr_get(ob[1], fn, "edges", E_BOOL, 1, 2, s2, &a[1]) < 0)
        goto done;
    const float *f = DATA(a[0], float);
    unsigned char *e = DATA(a[1], unsigned char);
    const float jf = (float)jump;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (h * w > PAR_MIN)
    for (Py_ssize_t r = 0; r < h; r++) {
        const Py_ssize_t r0 = r > 0 ? r - 1 : 0, r1 = r + 1 < h ? r + 1 : r;
        for (Py_ssize_t c = 0; c < w; c++) {
            const Py_ssize_t c0 = c > 0 ? c - 1 : 0, c1 = c + 1 < w ? c + 1 : c;
            unsigned char hit = 0;
            for (Py_ssize_t l = 0; l < nl && !hit; l++) {
                const float *fl = f + l * h * w;
                if (!isfinite(fl[r * w + c]))
                    continue;
                float hi = -INFINITY, lo = INFINITY;
                for (Py_ssize_t y = r0; y <= r1; y++)
                    for (Py_ssize_t x = c0; x <= c1; x++) {
                        const float v = fl[y * w + x];
                        if (isfinite(v)) {
                            hi = v > hi ? v : hi;
                            lo = v < lo ? v : lo;
                        }
                    }
                hit = (float)(hi - lo) > jf;
            }
            e[r * w + c] = hit;
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 2);
    return ret;
}
