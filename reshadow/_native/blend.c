/* The point-test composite of reshadow.composite's sparse engine (blend). */
#include "native.h"

/* clip(x, 0, 1) as numpy evaluates it in float32: NaN stays NaN, -0 stays
 * -0 (maximum keeps its first argument on a tie). */
static inline float clip01(float x)
{
    if (x < 0.0f)
        return 0.0f;
    if (x > 1.0f)
        return 1.0f;
    return x;
}

/* blend(A, za, B, zb, zeroisinf, out_rgba, out_z): every pixel composited
 * by the point test, in float32, as the sparse engine's numpy form does
 * (the exact pixels are written over it by the caller):
 *
 *   front = za <= zb (false where either is NaN)
 *   fa = front ? 1 : 1 - clip(alpha_B), fb = front ? 1 - clip(alpha_A) : 1
 *   rgba = A fa + B fb, each product rounded, then their sum; A where
 *   fb == 0 and B where fa == 0 (a hidden layer is not read: 0 * inf)
 *   z = the nearer of the layers that cover the pixel (alpha > 0), else of
 *   both, B only if strictly nearer; 0 for +inf with zeroisinf
 *
 * A, B (n, 4), za, zb (n,), out_rgba (n, 4), out_z (n,), float32, C
 * order; the outputs must not alias the inputs. */
PyObject *k_blend(PyObject *self, PyObject *args)
{
    static const char *fn = "blend";
    PyObject *ob[6];
    int zeroisinf;
    Arr a[6] = {0};
    PyObject *ret = NULL;
    if (!PyArg_ParseTuple(args, "OOOOpOO:blend", &ob[0], &ob[1], &ob[2], &ob[3],
                          &zeroisinf, &ob[4], &ob[5]))
        return NULL;
    const Py_ssize_t s4[] = {ANY, 4};
    if (arr_get(ob[0], fn, "A", E_F32, 0, 2, s4, &a[0]) < 0)
        goto done;
    const Py_ssize_t n = LEN(a[0], 0);
    const Py_ssize_t sn[] = {n}, sn4[] = {n, 4};
    if (arr_get(ob[1], fn, "za", E_F32, 0, 1, sn, &a[1]) < 0 ||
        arr_get(ob[2], fn, "B", E_F32, 0, 2, sn4, &a[2]) < 0 ||
        arr_get(ob[3], fn, "zb", E_F32, 0, 1, sn, &a[3]) < 0 ||
        arr_get(ob[4], fn, "out_rgba", E_F32, 1, 2, sn4, &a[4]) < 0 ||
        arr_get(ob[5], fn, "out_z", E_F32, 1, 1, sn, &a[5]) < 0)
        goto done;
    const float *A = DATA(a[0], float), *za = DATA(a[1], float);
    const float *B = DATA(a[2], float), *zb = DATA(a[3], float);
    float *rgba = DATA(a[4], float), *zo = DATA(a[5], float);
    Py_BEGIN_ALLOW_THREADS
#pragma omp parallel for schedule(static) if (n > PAR_MIN)
    for (Py_ssize_t i = 0; i < n; i++) {
        const float *pa = A + 4 * i, *pb = B + 4 * i;
        const float aa = pa[3], ab = pb[3];
        const int front = za[i] <= zb[i];
        const float fa = front ? 1.0f : 1.0f - clip01(ab);
        const float fb = front ? 1.0f - clip01(aa) : 1.0f;
        float *o = rgba + 4 * i;
        for (int c = 0; c < 4; c++) {
            const float t = pb[c] * fb;
            float v = pa[c] * fa;
            v = v + t;
            if (fb == 0.0f)
                v = pa[c];
            if (fa == 0.0f)
                v = pb[c];
            o[c] = v;
        }
        const int ca = aa > 0.0f, cb = ab > 0.0f;
        const float x = (ca || !cb) ? za[i] : INFINITY;
        const float y = (cb || !ca) ? zb[i] : INFINITY;
        float z = y < x ? y : x;
        if (zeroisinf && z == INFINITY)
            z = 0.0f;
        zo[i] = z;
    }
    Py_END_ALLOW_THREADS
    RETURN_NONE(ret);
done:
    arr_release(a, 6);
    return ret;
}
