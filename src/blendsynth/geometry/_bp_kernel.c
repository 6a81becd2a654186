/* Belief propagation's message updates (blendsynth.geometry.bp), compiled.
 *
 * The same float32 operations, in the same order, as the numpy path of
 * ``sequential_bp`` (``LabelSpace.min_convolve`` and the belief update), so the
 * messages and beliefs are bit for bit the same (tests/test_bp.py compares
 * them); built with -ffp-contract=off so no multiply-add is fused. Set sizes
 * 1 to 3; larger ones use the numpy path. The GIL is released while it runs.
 *
 * messages(cols, src, rev, belief, m_all, delta, moved, parents2, parents1,
 *          children2, faces, n_labels, n_characters, set_size, c_top, c_mid, c_low)
 *   for every message column c in cols (int64): a = belief[src[c]] - m_all[rev[c]],
 *   m = min_convolve(a) - its minimum, delta[i] = m - m_all[c], m_all[c] = m,
 *   moved[i] = max |delta[i]|. Tables as LabelSpace._tables (int64, C order);
 *   c_top, c_mid, c_low: float32(2 alpha (n_k - o)) for o = 0, 1, 2.
 *
 * accumulate(belief, delta, receivers, order, start, n_labels)
 *   belief[receivers[r]] += sum of delta[order[start[r]:start[r+1]]], the sum
 *   taken from zero in that order (as the incidence matrix product does).
 *
 * add_each(belief, delta, rows, n_labels)
 *   belief[rows[i]] += delta[i] in order (as np.add.at does).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "_kernel.h"

/* The caller (bp.py) passes C-contiguous int64 / float32 arrays of consistent
 * sizes and the row length L; only whole rows are checked here (_kernel.h). */

static float gather_min(const float *src, const int64_t *row, Py_ssize_t n)
{
    float v = src[row[0]];
    for (Py_ssize_t j = 1; j < n; j++) {
        float w = src[row[j]];
        if (w < v) v = w;
    }
    return v;
}

static PyObject *messages(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer cols, src, rev, belief, m_all, delta, moved, par2, par1, ch2, faces;
    Py_ssize_t L, k, nk;
    float c_top, c_mid, c_low;
    if (!PyArg_ParseTuple(args, "y*y*y*w*w*w*w*y*y*y*y*nnnfff", &cols, &src, &rev, &belief, &m_all, &delta, &moved,
                          &par2, &par1, &ch2, &faces, &L, &k, &nk, &c_top, &c_mid, &c_low))
        return NULL;
    Py_buffer *all[] = {&cols, &src, &rev, &belief, &m_all, &delta, &moved, &par2, &par1, &ch2, &faces};
    int done = 0;
    int ok = whole(&belief, 4 * L, NULL, "belief") && whole(&m_all, 4 * L, NULL, "m_all") && whole(&delta, 4 * L, NULL, "delta");
    if (ok && (nk < 1 || nk > 3 || k < nk || delta.len / (4 * L) < cols.len / 8 || moved.len / 4 < cols.len / 8)) {
        PyErr_SetString(PyExc_ValueError, "set size must be 1 to 3 and at most the characters; delta and moved one row per column");
        ok = 0;
    }
    if (ok) {
        const Py_ssize_t n = cols.len / 8;
        const Py_ssize_t n2 = k * (k - 1) / 2;
        const Py_ssize_t p2w = nk == 3 ? k - 2 : 0, p1w = nk >= 2 ? k - 1 : 0;
        const int64_t *c = cols.buf, *sr = src.buf, *rv = rev.buf, *t2 = par2.buf, *t1 = par1.buf, *cc = ch2.buf, *fa = faces.buf;
        const float *bl = belief.buf;
        float *ma = m_all.buf, *de = delta.buf, *mo = moved.buf;
        float *a = malloc(sizeof(float) * (size_t)(L + n2 + 2 * k + n2 + 1));
        if (!a) {
            PyErr_NoMemory();
        } else {
            float *best2 = a + L, *best1 = best2 + n2, *p1 = best1 + k, *p2 = p1 + k;
            Py_BEGIN_ALLOW_THREADS
            for (Py_ssize_t i = 0; i < n; i++) {
                const float *bs = bl + sr[c[i]] * L, *mr = ma + rv[c[i]] * L;
                float amin = INFINITY;
                for (Py_ssize_t l = 0; l < L; l++) {
                    a[l] = bs[l] - mr[l];
                    if (a[l] < amin) amin = a[l];
                }
                const float top = amin + c_top;
                const float *low = NULL; /* what the labels' (n_k - 1)-faces give */
                if (nk == 2) {
                    for (Py_ssize_t t = 0; t < k; t++) p1[t] = gather_min(a, t1 + t * p1w, p1w) + c_mid;
                    low = p1;
                } else if (nk == 3) {
                    for (Py_ssize_t t = 0; t < n2; t++) best2[t] = gather_min(a, t2 + t * p2w, p2w);
                    for (Py_ssize_t t = 0; t < k; t++) p1[t] = gather_min(best2, t1 + t * p1w, p1w) + c_mid;
                    for (Py_ssize_t t = 0; t < n2; t++) {
                        float x = best2[t] + c_low, y = gather_min(p1, cc + 2 * t, 2);
                        p2[t] = y < x ? y : x;
                    }
                    low = p2;
                }
                float *out = de + i * L;
                float mmin = INFINITY;
                for (Py_ssize_t l = 0; l < L; l++) {
                    float v = a[l] < top ? a[l] : top;
                    if (low) {
                        float w = gather_min(low, fa + l * nk, nk);
                        if (w < v) v = w;
                    }
                    out[l] = v;
                    if (v < mmin) mmin = v;
                }
                float *mc = ma + c[i] * L, most = 0.0f;
                for (Py_ssize_t l = 0; l < L; l++) {
                    float m = out[l] - mmin, d = m - mc[l];
                    mc[l] = m;
                    out[l] = d;
                    d = fabsf(d);
                    if (d > most) most = d;
                }
                mo[i] = most;
            }
            Py_END_ALLOW_THREADS
            free(a);
            done = 1;
        }
    }
    return FINISH(all, done);
}

static PyObject *accumulate(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer belief, delta, receivers, order, start;
    Py_ssize_t L;
    if (!PyArg_ParseTuple(args, "w*y*y*y*y*n", &belief, &delta, &receivers, &order, &start, &L)) return NULL;
    Py_buffer *all[] = {&belief, &delta, &receivers, &order, &start};
    int done = 0;
    if (whole(&belief, 4 * L, NULL, "belief") && whole(&delta, 4 * L, NULL, "delta")) {
        const Py_ssize_t nr = receivers.len / 8;
        const int64_t *rc = receivers.buf, *od = order.buf, *st = start.buf;
        float *bl = belief.buf;
        const float *de = delta.buf;
        float *sum = malloc(sizeof(float) * (size_t)(L + 1));
        if (!sum) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            for (Py_ssize_t r = 0; r < nr; r++) {
                memset(sum, 0, sizeof(float) * (size_t)L);
                for (int64_t j = st[r]; j < st[r + 1]; j++) {
                    const float *d = de + od[j] * L;
                    for (Py_ssize_t l = 0; l < L; l++) sum[l] += d[l];
                }
                float *b = bl + rc[r] * L;
                for (Py_ssize_t l = 0; l < L; l++) b[l] += sum[l];
            }
            Py_END_ALLOW_THREADS
            free(sum);
            done = 1;
        }
    }
    return FINISH(all, done);
}

static PyObject *add_each(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer belief, delta, rows;
    Py_ssize_t L;
    if (!PyArg_ParseTuple(args, "w*y*y*n", &belief, &delta, &rows, &L)) return NULL;
    Py_buffer *all[] = {&belief, &delta, &rows};
    int done = 0;
    if (whole(&belief, 4 * L, NULL, "belief") && whole(&delta, 4 * L, NULL, "delta")) {
        const Py_ssize_t n = rows.len / 8;
        const int64_t *rw = rows.buf;
        float *bl = belief.buf;
        const float *de = delta.buf;
        for (Py_ssize_t i = 0; i < n; i++) {
            float *b = bl + rw[i] * L;
            const float *d = de + i * L;
            for (Py_ssize_t l = 0; l < L; l++) b[l] += d[l];
        }
        done = 1;
    }
    return FINISH(all, done);
}

static PyMethodDef methods[] = {
    {"messages", messages, METH_VARARGS, "One group's message updates (see the file's comment)."},
    {"accumulate", accumulate, METH_VARARGS, "Beliefs += the summed deltas of each receiver."},
    {"add_each", add_each, METH_VARARGS, "Beliefs += each delta in turn."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_bp_kernel", "Compiled message updates of sequential BP.", -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__bp_kernel(void) { return PyModule_Create(&module); }
