/* The darkening of reshadow.shadows.apply.apply_shadow with per-pixel,
 * per-channel shares (shade_channels): its numpy arithmetic in float64,
 * one pass per pixel instead of a dozen passes over the image. */
#include "native.h"

/* numpy's maximum(a, b): a if a >= b or a is NaN, else b (NaN in b wins
 * over a number). */
static inline double npmax(double a, double b)
{
    return (a >= b || isnan(a)) ? a : b;
}

/* numpy's clip(x, 0, 1): maximum(x, 0), then minimum(., 1); NaN stays. */
static inline double npclip01(double x)
{
    double y = npmax(x, 0.0);
    return (y <= 1.0 || isnan(y)) ? y : 1.0;
}

/* shade_channels(img, idx, maps, wts, free, old, strength, channel, out,
 * new): img (n, 4) float32, idx (k,) int64 pixel indices (no rows: k = n,
 * every pixel in order), maps (L, n) float32, wts (L, k, 3) float64 (the
 * shares of the k pixels), free (L,) bool (the lights the 'channel' remedy
 * leaves alone; no rows: none), old (n,) float32 (the shadow channel read
 * as apply_shadow reads it, exact in float32; no rows: 0), out (n, 4)
 * float32, new (n,) float32, written at the k pixels only (out may be img,
 * new may be old: each pixel is read before it is written). Per pixel, as
 * apply_shadow:
 *
 *   black = 1 - clip(map, 0, 1), 0 where the map is not finite
 *   pc = clip(sum over the remedied lights, in order, of w * black, 0, 1)
 *   (per channel), fpc the same over the free ones
 *   colour = maximum(rgb, 0); total = c0 + c1 + c2
 *   cast = total > 0 ? (pc0 c0 + pc1 c1 + pc2 c2) / total : (pc0 + pc1 +
 *   pc2) / 3
 *   darken = channel ? maximum(0, cast - old) : cast; new = maximum(old,
 *   cast)
 *   kept = cast > 0 ? darken / cast : 0; lost = pc kept (+ fpc)
 *   out rgb = rgb * float32(1 - strength clip(lost, 0, 1)); alpha kept */
PyObject *k_shade_channels(PyObject *self, PyObject *args)
{
    static const char *fn = "shade_channels";
    PyObject *ob[8];
    double strength;
    int channel;
    Arr a[8] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOOOdpOO:shade_channels", &ob[0], &ob[1],
                          &ob[2], &ob[3], &ob[4], &ob[5], &strength, &channel,
                          &ob[6], &ob[7]))
        return NULL;
    const Py_ssize_t s4[] = {ANY, 4}, s1[] = {ANY}, s2[] = {ANY, ANY};
    if (arr_get(ob[0], fn, "img", E_F32, 0, 2, s4, &a[0]) < 0 ||
        arr_get(ob[1], fn, "idx", E_I64, 0, 1, s1, &a[1]) < 0 ||
        arr_get(ob[2], fn, "maps", E_F32, 0, 2, s2, &a[2]) < 0)
        goto done;
    const Py_ssize_t n = LEN(a[0], 0), nl = LEN(a[2], 0);
    const int all = LEN(a[1], 0) == 0;
    const Py_ssize_t k = all ? n : LEN(a[1], 0);
    const Py_ssize_t sw[] = {nl, k, 3}, sn4[] = {n, 4}, sn[] = {n};
    if (arr_dim(&a[2], fn, "maps", 1, n) < 0 ||
        arr_get(ob[3], fn, "wts", E_F64, 0, 3, sw, &a[3]) < 0 ||
        arr_get(ob[4], fn, "free", E_BOOL, 0, 1, s1, &a[4]) < 0 ||
        arr_get(ob[5], fn, "old", E_F32, 0, 1, s1, &a[5]) < 0 ||
        arr_get(ob[6], fn, "out", E_F32, 1, 2, sn4, &a[6]) < 0 ||
        arr_get(ob[7], fn, "new", E_F32, 1, 1, sn, &a[7]) < 0)
        goto done;
    const int has_free = LEN(a[4], 0) > 0, has_old = LEN(a[5], 0) > 0;
    if ((has_free && LEN(a[4], 0) != nl) || (has_old && LEN(a[5], 0) != n)) {
        PyErr_Format(PyExc_ValueError,
                     "%s: `free` must have %zd entries and `old` %zd (or none)",
                     fn, nl, n);
        goto done;
    }
    const int64_t *idx = DATA(a[1], int64_t);
    for (Py_ssize_t j = 0; !all && j < k; j++)
        if (idx[j] < 0 || idx[j] >= n) {
            index_error(fn, "idx");
            goto done;
        }
    const float *img = DATA(a[0], float), *maps = DATA(a[2], float);
    const double *wts = DATA(a[3], double);
    const float *old = DATA(a[5], float);
    const unsigned char *free_ = DATA(a[4], unsigned char);
    float *out = DATA(a[6], float), *nw = DATA(a[7], float);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (k > PAR_MIN)
    for (Py_ssize_t j = 0; j < k; j++) {
        const Py_ssize_t i = all ? j : (Py_ssize_t)idx[j];
        double pc[3] = {0.0, 0.0, 0.0}, fpc[3] = {0.0, 0.0, 0.0};
        for (Py_ssize_t l = 0; l < nl; l++) {
            const double m = (double)maps[l * n + i];
            const double b = isfinite(m) ? 1.0 - npclip01(m) : 0.0;
            const double *w = wts + 3 * (l * k + j);
            double *acc = (has_free && free_[l]) ? fpc : pc;
            for (int c = 0; c < 3; c++)
                acc[c] += w[c] * b;
        }
        const float *p = img + 4 * i;
        double col[3];
        for (int c = 0; c < 3; c++) {
            pc[c] = npclip01(pc[c]);
            fpc[c] = npclip01(fpc[c]);
            col[c] = npmax((double)p[c], 0.0);
        }
        const double total = col[0] + col[1] + col[2];
        const double cast =
            total > 0.0
                ? (pc[0] * col[0] + pc[1] * col[1] + pc[2] * col[2]) / total
                : (pc[0] + pc[1] + pc[2]) / 3.0;
        const double o = has_old ? (double)old[i] : 0.0;
        const double dark = channel ? npmax(0.0, cast - o) : cast;
        const double kept = cast > 0.0 ? dark / cast : 0.0;
        float f[3];
        for (int c = 0; c < 3; c++) {
            double lost = pc[c] * kept;
            if (has_free)
                lost = lost + fpc[c];
            f[c] = (float)(1.0 - strength * npclip01(lost));
        }
        const float alpha = p[3];
        float *q = out + 4 * i;
        for (int c = 0; c < 3; c++)
            q[c] = p[c] * f[c];
        q[3] = alpha;
        nw[i] = (float)npmax(o, cast);
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 8);
    return ret;
}
