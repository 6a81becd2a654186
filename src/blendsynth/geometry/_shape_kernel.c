/* Blends of the characters' per-vertex fields, compiled: the per-shape blend of
 * the synthesis (blendsynth.geometry.shape_blend) and each vertex's descriptor
 * misfit under its weights (blendsynth.geometry.descriptors.vertex_residuals).
 *
 * The same float64 operations, in the same order, as the numpy path of
 * ``shape_blend`` (sums over the characters taken k = 0, 1, ... from the first
 * product; the divergence's two sums per vertex taken in edge order from zero,
 * as np.bincount does), so both give the same bits (tests/test_shape_blend.py
 * compares them); built with -ffp-contract=off so no multiply-add is fused.
 * The GIL is released while it runs. Every index is checked against the array
 * it reads or writes: a bad one raises IndexError, nothing is written out of bounds.
 *
 * moving(values, tol2, mask) -> int
 *   mask[r] = 1 where row r of values (m, 3) float64 has x*x + y*y + z*z > tol2
 *   (or a finite row too long to square), else 0; returns the first row that
 *   is not finite, or -1.
 *
 * scatter(d, col, local, indices, values)
 *   d : (T, K, 3) float64; for every row r of values (m, 3) whose point
 *   indices[r] has local[indices[r]] = a >= 0: d[a, col] = values[r].
 *
 * blend(d, w, edges, rows, direct, rhs)
 *   d : (T, K, 3), w : (T, K) float64; edges : (E, 2) int64 local (i, j);
 *   rows : (M,) int64. direct (M, 3) = sum_k w[rows, k] d[rows, k];
 *   rhs (T, 3) = D^T e with e = sum_k w_e,k (d[j, k] - d[i, k]), w_e the mean
 *   of the endpoints' rows: the sum of e over the edges ending at a vertex
 *   minus the sum over those starting there.
 *
 * misfit(features, target, rows, cols, vals, weights, factor, out, chunk)
 *   features (K, m, 3), target (m, 3), weights (n, K) float64; (rows, cols, vals)
 *   the entries of the (n, m) sites-to-vertices map. For each entry
 *   r = sum_k weights[row, k] features[k, col] - target[col] and
 *   out[row] += (factor * val) * |r|^2, summed per chunk of ``chunk`` entries
 *   from zero and then added to out, as the numpy path's np.bincount per chunk.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "_kernel.h"

static PyObject *moving(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer values, mask;
    double tol2;
    if (!PyArg_ParseTuple(args, "y*dw*", &values, &tol2, &mask)) return NULL;
    Py_buffer *all[] = {&values, &mask};
    Py_ssize_t m, mm;
    int ok = whole(&values, 24, &m, "values") && whole(&mask, 1, &mm, "mask");
    if (ok && mm != m) {
        PyErr_SetString(PyExc_ValueError, "mask: one byte per row");
        ok = 0;
    }
    Py_ssize_t bad = -1;
    if (ok) {
        const double *v = values.buf;
        uint8_t *out = mask.buf;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t r = 0; r < m; r++) {
            double x = v[3 * r], y = v[3 * r + 1], z = v[3 * r + 2];
            double sq = x * x + y * y + z * z;
            if (isfinite(sq)) {
                out[r] = sq > tol2;
            } else if (isfinite(x) && isfinite(y) && isfinite(z)) {
                out[r] = 1; /* finite offsets too large to square: they move */
            } else {
                out[r] = 1;
                if (bad < 0) bad = r;
            }
        }
        Py_END_ALLOW_THREADS
    }
    RELEASE(all);
    if (!ok) return NULL;
    return PyLong_FromSsize_t(bad);
}

static PyObject *scatter(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer d, local, indices, values;
    Py_ssize_t col, k;
    if (!PyArg_ParseTuple(args, "w*nny*y*y*", &d, &col, &k, &local, &indices, &values)) return NULL;
    Py_buffer *all[] = {&d, &local, &indices, &values};
    Py_ssize_t t, n, m, mv;
    int ok = k > 0 && col >= 0 && col < k;
    if (!ok) PyErr_SetString(PyExc_ValueError, "column outside 0..K-1");
    ok = ok && whole(&d, 24 * k, &t, "d") && whole(&local, 8, &n, "local") && whole(&indices, 8, &m, "indices")
         && whole(&values, 24, &mv, "values");
    if (ok && mv != m) {
        PyErr_SetString(PyExc_ValueError, "values: one row per index");
        ok = 0;
    }
    if (ok) {
        double *out = d.buf;
        const int64_t *lo = local.buf, *ix = indices.buf;
        const double *v = values.buf;
        Py_ssize_t bad = -1;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t r = 0; r < m; r++) {
            int64_t p = ix[r];
            if (p < 0 || p >= n) { bad = r; break; }
            int64_t a = lo[p];
            if (a < 0) continue;
            if (a >= t) { bad = r; break; }
            memcpy(out + (a * k + col) * 3, v + r * 3, 3 * sizeof(double));
        }
        Py_END_ALLOW_THREADS
        if (bad >= 0) {
            PyErr_Format(PyExc_IndexError, "row %zd: point or local index out of range", bad);
            ok = 0;
        }
    }
    return FINISH(all, ok);
}

static PyObject *blend(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer d, w, edges, rows, direct, rhs;
    Py_ssize_t k;
    if (!PyArg_ParseTuple(args, "y*y*y*y*w*w*n", &d, &w, &edges, &rows, &direct, &rhs, &k)) return NULL;
    Py_buffer *all[] = {&d, &w, &edges, &rows, &direct, &rhs};
    Py_ssize_t t, tw, ne, m, md, tr;
    int ok = k > 0;
    if (!ok) PyErr_SetString(PyExc_ValueError, "K must be > 0");
    ok = ok && whole(&d, 24 * k, &t, "d") && whole(&w, 8 * k, &tw, "w") && whole(&edges, 16, &ne, "edges")
         && whole(&rows, 8, &m, "rows") && whole(&direct, 24, &md, "direct") && whole(&rhs, 24, &tr, "rhs");
    if (ok && (tw != t || md != m || tr != t)) {
        PyErr_SetString(PyExc_ValueError, "w and rhs: one row per row of d; direct: one per row index");
        ok = 0;
    }
    double *sums = NULL;
    if (ok && !(sums = calloc((size_t)(6 * t + 1), sizeof(double)))) {
        PyErr_NoMemory();
        ok = 0;
    }
    if (ok) {
        const double *dd = d.buf, *ww = w.buf;
        const int64_t *ed = edges.buf, *rw = rows.buf;
        double *dir = direct.buf, *out = rhs.buf, *ends = sums, *starts = sums + 3 * t;
        Py_ssize_t bad = -1;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t r = 0; r < m; r++) {
            int64_t a = rw[r];
            if (a < 0 || a >= t) { bad = r; break; }
            const double *wa = ww + a * k, *da = dd + a * k * 3;
            double x = wa[0] * da[0], y = wa[0] * da[1], z = wa[0] * da[2];
            for (Py_ssize_t c = 1; c < k; c++) {
                x = x + wa[c] * da[3 * c];
                y = y + wa[c] * da[3 * c + 1];
                z = z + wa[c] * da[3 * c + 2];
            }
            dir[3 * r] = x;
            dir[3 * r + 1] = y;
            dir[3 * r + 2] = z;
        }
        for (Py_ssize_t e = 0; bad < 0 && e < ne; e++) {
            int64_t i = ed[2 * e], j = ed[2 * e + 1];
            if (i < 0 || i >= t || j < 0 || j >= t) { bad = m + e; break; }
            const double *wi = ww + i * k, *wj = ww + j * k, *di = dd + i * k * 3, *dj = dd + j * k * 3;
            double we = 0.5 * (wi[0] + wj[0]);
            double x = we * (dj[0] - di[0]), y = we * (dj[1] - di[1]), z = we * (dj[2] - di[2]);
            for (Py_ssize_t c = 1; c < k; c++) {
                we = 0.5 * (wi[c] + wj[c]);
                x = x + we * (dj[3 * c] - di[3 * c]);
                y = y + we * (dj[3 * c + 1] - di[3 * c + 1]);
                z = z + we * (dj[3 * c + 2] - di[3 * c + 2]);
            }
            ends[3 * j] += x;
            ends[3 * j + 1] += y;
            ends[3 * j + 2] += z;
            starts[3 * i] += x;
            starts[3 * i + 1] += y;
            starts[3 * i + 2] += z;
        }
        if (bad < 0)
            for (Py_ssize_t q = 0; q < 3 * t; q++) out[q] = ends[q] - starts[q];
        Py_END_ALLOW_THREADS
        free(sums);
        if (bad >= 0) {
            if (bad < m) PyErr_Format(PyExc_IndexError, "row %zd: index out of range", bad);
            else PyErr_Format(PyExc_IndexError, "edge %zd: vertex out of range", bad - m);
            ok = 0;
        }
    }
    return FINISH(all, ok);
}

static PyObject *misfit(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer features, target, rows, cols, vals, weights, out;
    double factor;
    Py_ssize_t chunk;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*dw*n", &features, &target, &rows, &cols, &vals, &weights, &factor, &out, &chunk))
        return NULL;
    Py_buffer *all[] = {&features, &target, &rows, &cols, &vals, &weights, &out};
    Py_ssize_t m, nnz, nc, nv, n, kf;
    int ok = whole(&target, 24, &m, "target") && whole(&rows, 8, &nnz, "rows") && whole(&cols, 8, &nc, "cols")
             && whole(&vals, 8, &nv, "vals") && whole(&out, 8, &n, "out");
    Py_ssize_t k = ok && n > 0 ? weights.len / 8 / n : 0;
    ok = ok && k > 0 && weights.len == 8 * n * k && whole(&features, 24 * m > 0 ? 24 * m : 1, &kf, "features") && kf == k;
    if (ok && (nc != nnz || nv != nnz || chunk < 1)) ok = 0;
    if (!ok) {
        if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "misfit: inconsistent sizes");
        return FINISH(all, 0);
    }
    double *tmp = calloc((size_t)n + 1, sizeof(double));
    int64_t *seen = malloc(sizeof(int64_t) * ((size_t)(chunk < nnz ? chunk : nnz) + 1));
    uint8_t *flag = calloc((size_t)n + 1, 1);
    if (!tmp || !seen || !flag) {
        free(tmp); free(seen); free(flag);
        PyErr_NoMemory();
        return FINISH(all, 0);
    }
    const double *f = features.buf, *t = target.buf, *v = vals.buf, *w = weights.buf;
    const int64_t *rw = rows.buf, *cl = cols.buf;
    double *o = out.buf;
    Py_ssize_t bad = -1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t s0 = 0; s0 < nnz && bad < 0; s0 += chunk) {
        Py_ssize_t s1 = s0 + chunk < nnz ? s0 + chunk : nnz, count = 0;
        for (Py_ssize_t e = s0; e < s1; e++) {
            int64_t i = rw[e], c = cl[e];
            if (i < 0 || i >= n || c < 0 || c >= m) { bad = e; break; }
            const double *wi = w + i * k;
            double x = f[3 * c] * wi[0], y = f[3 * c + 1] * wi[0], z = f[3 * c + 2] * wi[0];
            for (Py_ssize_t q = 1; q < k; q++) {
                const double *fq = f + (q * m + c) * 3;
                x = x + fq[0] * wi[q];
                y = y + fq[1] * wi[q];
                z = z + fq[2] * wi[q];
            }
            x = x - t[3 * c];
            y = y - t[3 * c + 1];
            z = z - t[3 * c + 2];
            double rr = x * x + y * y;
            rr = rr + z * z;
            if (!flag[i]) { flag[i] = 1; seen[count++] = i; }
            tmp[i] += (factor * v[e]) * rr;
        }
        for (Py_ssize_t q = 0; q < count; q++) {
            int64_t i = seen[q];
            o[i] += tmp[i];
            tmp[i] = 0.0;
            flag[i] = 0;
        }
    }
    Py_END_ALLOW_THREADS
    free(tmp); free(seen); free(flag);
    if (bad >= 0) {
        PyErr_Format(PyExc_IndexError, "entry %zd: vertex or site out of range", bad);
        return FINISH(all, 0);
    }
    return FINISH(all, 1);
}

static PyMethodDef methods[] = {
    {"moving", moving, METH_VARARGS, "Rows longer than a tolerance; the first row that is not finite."},
    {"scatter", scatter, METH_VARARGS, "d[local[indices[r]], col] = values[r] where local >= 0."},
    {"misfit", misfit, METH_VARARGS, "Each vertex's descriptor misfit under its weights."},
    {"blend", blend, METH_VARARGS, "The direct blend on rows and the divergence of the blended edge vectors."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_shape_kernel", NULL, -1, methods};

PyMODINIT_FUNC PyInit__shape_kernel(void) { return PyModule_Create(&module); }
