/* The skin textures' pyramid filters, compiled (blendsynth.images.skin).
 *
 * The same float32 operations, in the same order, as the numpy path of
 * ``skin._reduce_axis`` and ``skin._expand_axis`` (edges replicated), so both give
 * the same bits (tests/test_skin.py compares them); built with -ffp-contract=off
 * so no multiply-add is fused. The GIL is released while they run.
 *
 * reduce(src, dst, rows, cols, channels, axis)
 *   src (rows, cols, channels) float32, C order. axis 0: dst (ceil(rows / 2), cols,
 *   channels); axis 1: dst (rows, ceil(cols / 2), channels). Along the axis, output
 *   i = ((x[2i] * 6 + (x[2i-1] + x[2i+1]) * 4) + x[2i-2] + x[2i+2]) * (1 / 16).
 *
 * expand(src, dst, rows, cols, channels, axis, n)
 *   src (rows, cols, channels) float32; along the axis the output has n samples
 *   (n <= 2 x the input's): output 2i = (x[i-1] + x[i+1]) * 0.125 + x[i] * 0.75,
 *   output 2i + 1 = (x[i] + x[i+1]) * 0.5.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>

#include "../geometry/_kernel.h"

static inline Py_ssize_t clampi(Py_ssize_t i, Py_ssize_t n)
{
    return i < 0 ? 0 : (i >= n ? n - 1 : i);
}

/* Output i of the reduce along a line of n samples, stride s, from a, into b[i * t]. */
static inline void reduce_one(const float *a, Py_ssize_t n, Py_ssize_t s, float *b, Py_ssize_t t, Py_ssize_t i)
{
    Py_ssize_t c = 2 * i;
    float x0 = a[clampi(c - 2, n) * s], x1 = a[clampi(c - 1, n) * s], x2 = a[clampi(c, n) * s];
    float x3 = a[clampi(c + 1, n) * s], x4 = a[clampi(c + 2, n) * s];
    float v = x2 * 6.0f;
    v = v + (x1 + x3) * 4.0f;
    v = v + x0;
    v = v + x4;
    b[i * t] = v * (float)(1.0 / 16.0);
}

/* Output o of the expand along a line of m samples, stride s, from a, into *d. */
static inline void expand_one(const float *a, Py_ssize_t m, Py_ssize_t s, float *d, Py_ssize_t o)
{
    Py_ssize_t i = o / 2;
    if (o % 2 == 0) {
        float l = a[clampi(i - 1, m) * s], c = a[clampi(i, m) * s], r = a[clampi(i + 1, m) * s];
        *d = (l + r) * 0.125f + c * 0.75f;
    } else {
        float c = a[clampi(i, m) * s], r = a[clampi(i + 1, m) * s];
        *d = (c + r) * 0.5f;
    }
}

/* One row of n pixels of ch channels (contiguous), reduced along it: the samples whose five
 * taps lie inside the row without clamping, channel by channel in the inner loop; the same
 * sums in the same order as reduce_one, which does the edges. Inlined with a constant ch
 * (1, 3, 4) so that the compiler unrolls the channels. */
static inline __attribute__((always_inline)) void reduce_row_ch(const float *a, Py_ssize_t n, const Py_ssize_t ch, float *b)
{
    Py_ssize_t m = (n + 1) / 2;
    Py_ssize_t lo = 1, hi = (n - 3) / 2;  /* outputs i with 2i - 2 >= 0 and 2i + 2 <= n - 1 */
    for (Py_ssize_t k = 0; k < ch; k++) {  /* the edges */
        for (Py_ssize_t i = 0; i < lo && i < m; i++) reduce_one(a + k, n, ch, b + k, ch, i);
        for (Py_ssize_t i = hi + 1 > lo ? hi + 1 : lo; i < m; i++) reduce_one(a + k, n, ch, b + k, ch, i);
    }
    for (Py_ssize_t i = lo; i <= hi; i++) {
        const float *p = a + (2 * i - 2) * ch;
        float *o = b + i * ch;
        for (Py_ssize_t k = 0; k < ch; k++) {
            float v = p[2 * ch + k] * 6.0f;
            v = v + (p[ch + k] + p[3 * ch + k]) * 4.0f;
            v = v + p[k];
            v = v + p[4 * ch + k];
            o[k] = v * (float)(1.0 / 16.0);
        }
    }
}

static void reduce_row(const float *a, Py_ssize_t n, Py_ssize_t ch, float *b)
{
    switch (ch) {
    case 1: reduce_row_ch(a, n, 1, b); break;
    case 3: reduce_row_ch(a, n, 3, b); break;
    case 4: reduce_row_ch(a, n, 4, b); break;
    default: reduce_row_ch(a, n, ch, b);
    }
}

/* One row of m pixels of ch channels expanded along it to n: the interior without clamping,
 * the same sums as expand_one, which does the edges (inlined with a constant ch as above). */
static inline __attribute__((always_inline)) void expand_row_ch(const float *a, Py_ssize_t m, const Py_ssize_t ch, float *b, Py_ssize_t n)
{
    Py_ssize_t i = 1;
    for (Py_ssize_t o = 0; o < 2 && o < n; o++)
        for (Py_ssize_t k = 0; k < ch; k++) expand_one(a + k, m, ch, b + o * ch + k, o);
    for (; i + 1 < m && 2 * i + 1 < n; i++) {  /* outputs 2i and 2i + 1, their taps inside the row */
        const float *l = a + (i - 1) * ch, *c = a + i * ch, *r = a + (i + 1) * ch;
        float *d0 = b + 2 * i * ch, *d1 = d0 + ch;
        for (Py_ssize_t k = 0; k < ch; k++) d0[k] = (l[k] + r[k]) * 0.125f + c[k] * 0.75f;
        for (Py_ssize_t k = 0; k < ch; k++) d1[k] = (c[k] + r[k]) * 0.5f;
    }
    for (Py_ssize_t o = 2 * i; o < n; o++)
        for (Py_ssize_t k = 0; k < ch; k++) expand_one(a + k, m, ch, b + o * ch + k, o);
}

static void expand_row(const float *a, Py_ssize_t m, Py_ssize_t ch, float *b, Py_ssize_t n)
{
    switch (ch) {
    case 1: expand_row_ch(a, m, 1, b, n); break;
    case 3: expand_row_ch(a, m, 3, b, n); break;
    case 4: expand_row_ch(a, m, 4, b, n); break;
    default: expand_row_ch(a, m, ch, b, n);
    }
}

static int check(Py_buffer *src, Py_buffer *dst, Py_ssize_t in_floats, Py_ssize_t out_floats)
{
    if (src->len != in_floats * (Py_ssize_t)sizeof(float) || dst->len != out_floats * (Py_ssize_t)sizeof(float)) {
        PyErr_SetString(PyExc_ValueError, "pyramid: the arrays do not have the sizes given");
        return 0;
    }
    return 1;
}

static PyObject *reduce(PyObject *self, PyObject *args)
{
    Py_buffer src, dst;
    Py_ssize_t rows, cols, ch;
    int axis;
    if (!PyArg_ParseTuple(args, "y*w*nnni", &src, &dst, &rows, &cols, &ch, &axis)) return NULL;
    Py_buffer *bufs[] = {&src, &dst};
    Py_ssize_t out = axis == 0 ? ((rows + 1) / 2) * cols * ch : rows * ((cols + 1) / 2) * ch;
    if (rows < 1 || cols < 1 || ch < 1 || (axis != 0 && axis != 1) || !check(&src, &dst, rows * cols * ch, out))
        return FINISH(bufs, 0);
    const float *a = (const float *)src.buf;
    float *b = (float *)dst.buf;
    Py_BEGIN_ALLOW_THREADS
    if (axis == 0) {  /* row by row, each a contiguous run: the same sums as reduce_one's */
        Py_ssize_t line = cols * ch, m = (rows + 1) / 2;
        for (Py_ssize_t i = 0; i < m; i++) {
            Py_ssize_t c = 2 * i;
            const float *x0 = a + clampi(c - 2, rows) * line, *x1 = a + clampi(c - 1, rows) * line, *x2 = a + clampi(c, rows) * line;
            const float *x3 = a + clampi(c + 1, rows) * line, *x4 = a + clampi(c + 2, rows) * line;
            float *o = b + i * line;
            for (Py_ssize_t j = 0; j < line; j++) {
                float v = x2[j] * 6.0f;
                v = v + (x1[j] + x3[j]) * 4.0f;
                v = v + x0[j];
                v = v + x4[j];
                o[j] = v * (float)(1.0 / 16.0);
            }
        }
    } else {
        Py_ssize_t m = (cols + 1) / 2;
        for (Py_ssize_t r = 0; r < rows; r++) reduce_row(a + r * cols * ch, cols, ch, b + r * m * ch);
    }
    Py_END_ALLOW_THREADS
    return FINISH(bufs, 1);
}

static PyObject *expand(PyObject *self, PyObject *args)
{
    Py_buffer src, dst;
    Py_ssize_t rows, cols, ch, n;
    int axis;
    if (!PyArg_ParseTuple(args, "y*w*nnnin", &src, &dst, &rows, &cols, &ch, &axis, &n)) return NULL;
    Py_buffer *bufs[] = {&src, &dst};
    Py_ssize_t in_len = axis == 0 ? rows : cols;
    Py_ssize_t out = axis == 0 ? n * cols * ch : rows * n * ch;
    if (rows < 1 || cols < 1 || ch < 1 || (axis != 0 && axis != 1) || n < 1 || n > 2 * in_len ||
        !check(&src, &dst, rows * cols * ch, out))
        return FINISH(bufs, 0);
    const float *a = (const float *)src.buf;
    float *b = (float *)dst.buf;
    Py_BEGIN_ALLOW_THREADS
    if (axis == 0) {  /* row by row, as expand_one computes each sample */
        Py_ssize_t line = cols * ch;
        for (Py_ssize_t o = 0; o < n; o++) {
            Py_ssize_t i = o / 2;
            float *d = b + o * line;
            if (o % 2 == 0) {
                const float *l = a + clampi(i - 1, rows) * line, *c = a + clampi(i, rows) * line, *r = a + clampi(i + 1, rows) * line;
                for (Py_ssize_t j = 0; j < line; j++) d[j] = (l[j] + r[j]) * 0.125f + c[j] * 0.75f;
            } else {
                const float *c = a + clampi(i, rows) * line, *r = a + clampi(i + 1, rows) * line;
                for (Py_ssize_t j = 0; j < line; j++) d[j] = (c[j] + r[j]) * 0.5f;
            }
        }
    } else {
        for (Py_ssize_t r = 0; r < rows; r++) expand_row(a + r * cols * ch, cols, ch, b + r * n * ch, n);
    }
    Py_END_ALLOW_THREADS
    return FINISH(bufs, 1);
}

static PyMethodDef methods[] = {
    {"reduce", reduce, METH_VARARGS, "The pyramid's reduce along one axis (see the module's comment)."},
    {"expand", expand, METH_VARARGS, "The pyramid's expand along one axis (see the module's comment)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_pyramid_kernel", NULL, -1, methods};

PyMODINIT_FUNC PyInit__pyramid_kernel(void) { return PyModule_Create(&module); }
