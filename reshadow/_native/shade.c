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

/* numpy's maximum(0.0, x): NaN stays NaN. */
static inline double max0(double x)
{
    return (x > 0.0 || isnan(x)) ? x : 0.0;
}

/* light_irradiance(p, n, q, kind, centre, radius, axis, scale, intensity,
 * out[, weights]): the unoccluded irradiance of a point, directional or
 * area light at points p (M, 3) with normals n (M, 3) (NaN rows: cosine
 * 1), no colour:
 * the sum over the light's rows q (S, 3) of
 * reshadow.shadows.radiometry.sample_weights' weights, into out (M,)
 * float64, row by row in order:
 *
 *   directional (kind 3): q the unit direction towards the light,
 *                    w = (n . q NaN ? 1 : max(n . q, 0))
 *   else:            v = q - p, d2 = v . v, l = v / sqrt(d2) (0 where
 *                    d2 = 0), w = (n . l NaN ? 1 : max(n . l, 0)) *
 *                    (d2 > 0 ? 1 / d2 : 0), and for an area light
 *   sphere (kind 1): w *= max(0, -(l . (q - centre) / radius)) * scale
 *   rect (kind 2):   w *= max(0, -(l . axis)) * scale
 *   out += intensity * w
 *
 * kind 0 is a point light (its one row its position). scale: 4 / S for a
 * sphere, 1 / S for a rect (dA cos over L's normalisation); axis the
 * rect's emitting unit normal. weights (S, M) float64, optional: each
 * row's intensity * w, the terms of the sum. */
PyObject *k_light_irradiance(PyObject *self, PyObject *args)
{
    static const char *fn = "light_irradiance";
    PyObject *ob[7] = {0};
    int kind;
    double radius, scale, intensity;
    Arr a[7] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOiOdOddO|O:light_irradiance", &ob[0], &ob[1],
                          &ob[2], &kind, &ob[3], &radius, &ob[4], &scale,
                          &intensity, &ob[5], &ob[6]))
        return NULL;
    const Py_ssize_t s3[] = {ANY, 3}, v3[] = {3};
    if (arr_get(ob[0], fn, "p", E_F64, 0, 2, s3, &a[0]) < 0)
        goto done;
    const Py_ssize_t m = LEN(a[0], 0);
    const Py_ssize_t sm3[] = {m, 3}, sm[] = {m};
    if (arr_get(ob[1], fn, "n", E_F64, 0, 2, sm3, &a[1]) < 0 ||
        arr_get(ob[2], fn, "q", E_F64, 0, 2, s3, &a[2]) < 0 ||
        arr_get(ob[3], fn, "centre", E_F64, 0, 1, v3, &a[3]) < 0 ||
        arr_get(ob[4], fn, "axis", E_F64, 0, 1, v3, &a[4]) < 0 ||
        arr_get(ob[5], fn, "out", E_F64, 1, 1, sm, &a[5]) < 0)
        goto done;
    const Py_ssize_t ns = LEN(a[2], 0);
    const Py_ssize_t ssm[] = {ns, m};
    const int each = ob[6] != NULL && ob[6] != Py_None;
    if (each && arr_get(ob[6], fn, "weights", E_F64, 1, 2, ssm, &a[6]) < 0)
        goto done;
    double *wout = each ? DATA(a[6], double) : NULL;
    if (kind < 0 || kind > 3) {
        PyErr_Format(PyExc_ValueError,
                     "%s: kind must be 0 (point), 1 (sphere), 2 (rect) or 3 "
                     "(directional)",
                     fn);
        goto done;
    }
    const double *p = DATA(a[0], double), *nr = DATA(a[1], double);
    const double *q = DATA(a[2], double), *c = DATA(a[3], double);
    const double *ax = DATA(a[4], double);
    double *out = DATA(a[5], double);
    /* Each sample's emitting direction, once: (q - centre) / radius for a
     * sphere, as numpy makes it a sample at a time; the axis for a rect */
    double *em = PyMem_RawMalloc((size_t)(ns > 0 ? ns : 1) * 3 * sizeof(double));
    if (em == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    for (Py_ssize_t k = 0; k < ns; k++)
        for (int j = 0; j < 3; j++)
            em[3 * k + j] = kind == 1 ? (q[3 * k + j] - c[j]) / radius : ax[j];
    const int area = kind == 1 || kind == 2;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (m > PAR_MIN)
    for (Py_ssize_t i = 0; i < m; i++) {
        const double *pi = p + 3 * i, *ni = nr + 3 * i;
        double total = 0.0;
        for (Py_ssize_t k = 0; k < ns; k++) {
            const double *s = q + 3 * k;
            if (kind == 3) {
                const double cn = ni[0] * s[0] + ni[1] * s[1] + ni[2] * s[2];
                const double cr = isnan(cn) ? 1.0 : (cn >= 0.0 ? cn : 0.0);
                const double wk = intensity * cr;
                if (wout != NULL)
                    wout[k * m + i] = wk;
                total += wk;
                continue;
            }
            const double v0 = s[0] - pi[0], v1 = s[1] - pi[1], v2 = s[2] - pi[2];
            const double d2 = v0 * v0 + v1 * v1 + v2 * v2;
            const double dist = sqrt(d2);
            double l0 = 0.0, l1 = 0.0, l2 = 0.0;
            if (dist > 0.0) { /* false for NaN: 0, as numpy's where */
                l0 = v0 / dist;
                l1 = v1 / dist;
                l2 = v2 / dist;
            }
            const double falloff = d2 > 0.0 ? 1.0 / d2 : 0.0;
            const double cn = ni[0] * l0 + ni[1] * l1 + ni[2] * l2;
            const double cr = isnan(cn) ? 1.0 : (cn >= 0.0 ? cn : 0.0);
            double w = cr * falloff;
            if (area) {
                const double *e = em + 3 * k;
                const double t = -(l0 * e[0] + l1 * e[1] + l2 * e[2]);
                w *= max0(t) * scale;
            }
            if (wout != NULL)
                wout[k * m + i] = intensity * w;
            total += intensity * w;
        }
        out[i] = total;
    }
    Py_END_ALLOW_THREADS
    PyMem_RawFree(em);
    ret = Py_None;
    Py_INCREF(ret);
done:
    arr_release(a, 7);
    return ret;
}

/* normalize_shares(e, lo, hi): each pixel's shares of its lights'
 * irradiance, in place over pixels lo .. hi - 1 of e (L, K, 3) float64, a
 * pixel and channel at a time: NaN and infinite values count 0 (no light),
 * the lights' sum in order, then each e / sum where the sum is above 0
 * (else 0), clipped to 0 .. 1: numpy's nan_to_num, sum(0), divide(where=)
 * and clip in one pass. */
PyObject *k_normalize_shares(PyObject *self, PyObject *args)
{
    static const char *fn = "normalize_shares";
    PyObject *ob;
    Py_ssize_t lo, hi;
    Arr a[1] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "Onn:normalize_shares", &ob, &lo, &hi))
        return NULL;
    const Py_ssize_t s3[] = {ANY, ANY, 3};
    if (arr_get(ob, fn, "e", E_F64, 1, 3, s3, &a[0]) < 0)
        goto done;
    const Py_ssize_t nl = LEN(a[0], 0), m = 3 * LEN(a[0], 1);
    if (lo < 0 || hi < lo || hi > LEN(a[0], 1)) {
        PyErr_Format(PyExc_ValueError, "%s: pixels %zd .. %zd out of range", fn,
                     lo, hi);
        goto done;
    }
    double *e = DATA(a[0], double);
    const Py_ssize_t i0 = 3 * lo, i1 = 3 * hi;
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (i1 - i0 > PAR_MIN)
    for (Py_ssize_t i = i0; i < i1; i++) {
        double total = 0.0;
        for (Py_ssize_t l = 0; l < nl; l++) {
            double *x = e + l * m + i;
            if (!isfinite(*x))
                *x = 0.0;
            total = l == 0 ? *x : total + *x;
        }
        for (Py_ssize_t l = 0; l < nl; l++) {
            double *x = e + l * m + i;
            const double v = total > 0.0 ? *x / total : 0.0;
            *x = v < 0.0 ? 0.0 : (v > 1.0 ? 1.0 : v);
        }
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 1);
    return ret;
}
