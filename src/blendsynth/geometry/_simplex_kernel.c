/* The unary costs of the composition (blendsynth.compose.unary_parts), compiled.
 *
 * For every sample and every candidate set of m <= 3 characters: the exact
 * simplex least squares of blendsynth.geometry.simplex (every face of the
 * simplex tried, smallest first, in itertools.combinations order; a larger
 * face must win by more than TIE_TOL x scale), with the same float64
 * operations in the same order as its numpy path (r = 1 and r = 2 reduced
 * systems solved in closed form), so the costs are the same bits; built with
 * -ffp-contract=off so no multiply-add is fused. The GIL is released.
 *
 * costs(gram, linear, constant, subsets, m, misfit, purity, feasibility_tol,
 *       singular_tol, tie_tol, purity_tie_break)
 *   gram (S, K, K), linear (S, K), constant (S,) float64; subsets (L, m) int64;
 *   misfit (S, L) = max(f*, 0) and purity (S, L) = purity_tie_break x (1 - |w*|^2)
 *   of each sample's minimiser w* over each set.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>

#include "_kernel.h"

typedef struct {
    double feasibility, singular, tie;
} Tolerances;

/* np.max's step: NaN, once seen, stays */
static double nan_max(double best, double x)
{
    if (isnan(best)) return best;
    return (x > best || isnan(x)) ? x : best;
}

/* The face's minimiser into w (m entries) and whether it lies in the face (simplex._face_minimiser). */
static int face(const double g[3][3], const double *lin, int m, const int *sup, int size, double scale,
                const Tolerances *tol, double *w)
{
    for (int i = 0; i < m; i++) w[i] = 0.0;
    int s0 = sup[0];
    if (size == 1) {
        w[s0] = 1.0;
        return 1;
    }
    double g00 = g[s0][s0];
    int ok;
    if (size == 2) {
        int a = sup[1];
        double ga0 = g[a][s0];
        double h = ((g[a][a] - ga0) - ga0) + g00;
        double gg = ((ga0 - g00) - lin[a]) + lin[s0];
        ok = h > tol->singular * scale;
        double t = (-gg) / (ok ? h : 1.0);
        w[a] = t;
        w[s0] = 1.0 - t;
    } else {
        int r0 = sup[1], r1 = sup[2];
        double ga0 = g[r0][s0], ga1 = g[r1][s0];
        double a = ((g[r0][r0] - ga0) - ga0) + g00;
        double bb = ((g[r0][r1] - ga0) - ga1) + g00;
        double d = ((g[r1][r1] - ga1) - ga1) + g00;
        double q0 = ((ga0 - g00) - lin[r0]) + lin[s0];
        double q1 = ((ga1 - g00) - lin[r1]) + lin[s0];
        double det = a * d - bb * bb;
        ok = det > tol->singular * scale * scale;
        double inv = 1.0 / (ok ? det : 1.0);
        double t0 = ((-d) * q0 + bb * q1) * inv;
        double t1 = (bb * q0 - a * q1) * inv;
        w[r0] = t0;
        w[r1] = t1;
        w[s0] = 1.0 - (t0 + t1);
    }
    for (int i = 0; i < size; i++)
        if (!(w[sup[i]] >= -tol->feasibility)) ok = 0;
    for (int i = 0; i < m; i++) {
        if (w[i] < 0.0) w[i] = 0.0; /* np.clip(w, 0, None); NaN stays NaN */
    }
    double total = w[0]; /* as numpy sums a row: left to right */
    for (int i = 1; i < m; i++) total = total + w[i];
    double div = total > 0 ? total : 1.0;
    for (int i = 0; i < m; i++) w[i] = w[i] / div;
    return ok;
}

/* f(w) for w supported on sup (simplex._objective). */
static double objective(const double g[3][3], const double *lin, double c, const double *w, const int *sup, int size)
{
    double f = c;
    for (int p = 0; p < size; p++) {
        int i = sup[p];
        double wi = w[i];
        f = f - 2.0 * lin[i] * wi;
        f = f + g[i][i] * wi * wi;
        for (int q = p + 1; q < size; q++) {
            int j = sup[q];
            f = f + 2.0 * g[i][j] * wi * w[j];
        }
    }
    return f;
}

static const int FACES[3][7][4] = {
    /* {size, members...} in itertools.combinations order, by size */
    {{1, 0}},
    {{1, 0}, {1, 1}, {2, 0, 1}},
    {{1, 0}, {1, 1}, {1, 2}, {2, 0, 1}, {2, 0, 2}, {2, 1, 2}, {3, 0, 1, 2}},
};
static const int N_FACES[3] = {1, 3, 7};

static PyObject *costs(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer gram, linear, constant, subsets, misfit, purity;
    Py_ssize_t m;
    Tolerances tol;
    double tie_break;
    if (!PyArg_ParseTuple(args, "y*y*y*y*nw*w*dddd", &gram, &linear, &constant, &subsets, &m, &misfit, &purity,
                          &tol.feasibility, &tol.singular, &tol.tie, &tie_break))
        return NULL;
    Py_buffer *all[] = {&gram, &linear, &constant, &subsets, &misfit, &purity};
    int ok = 1;
    Py_ssize_t s_count = constant.len / 8, k = 0, labels = 0;
    if (m < 1 || m > 3 || s_count <= 0 || linear.len % (8 * s_count) != 0) ok = 0;
    if (ok) {
        k = linear.len / 8 / s_count;
        labels = subsets.len / (8 * m);
        ok = k >= m && gram.len == 8 * s_count * k * k && subsets.len == 8 * m * labels
             && misfit.len == 8 * s_count * labels && purity.len == 8 * s_count * labels;
    }
    const int64_t *sets = subsets.buf;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "costs: inconsistent sizes (or set size not 1 to 3)");
    } else {
        for (Py_ssize_t l = 0; l < labels * m; l++)
            if (sets[l] < 0 || sets[l] >= k) ok = 0;
        if (!ok) PyErr_SetString(PyExc_IndexError, "costs: a candidate set names a character outside 0..K-1");
    }
    if (ok) {
        const double *gr = gram.buf, *li = linear.buf, *co = constant.buf;
        double *mis = misfit.buf, *pur = purity.buf;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t s = 0; s < s_count; s++) {
            const double *gs = gr + s * k * k, *ls = li + s * k;
            double c = co[s];
            for (Py_ssize_t l = 0; l < labels; l++) {
                const int64_t *set = sets + l * m;
                double g[3][3], lin[3], diag_max = -INFINITY, lin_max = -INFINITY;
                for (int a = 0; a < m; a++) {
                    for (int b = 0; b < m; b++) g[a][b] = gs[set[a] * k + set[b]];
                    lin[a] = ls[set[a]];
                    diag_max = nan_max(diag_max, g[a][a]);
                    lin_max = nan_max(lin_max, fabs(lin[a]));
                }
                double ac = fabs(c);
                double scale = ((ac >= diag_max || isnan(ac)) ? ac : diag_max) + lin_max; /* np.maximum */
                if (!(scale > 0)) scale = 1.0;
                double best_w[3] = {0.0, 0.0, 0.0}, best_f = INFINITY, w[3];
                for (int fi = 0; fi < N_FACES[m - 1]; fi++) {
                    const int *spec = FACES[m - 1][fi];
                    int size = spec[0];
                    int fok = face(g, lin, (int)m, spec + 1, size, scale, &tol, w);
                    double f = objective(g, lin, c, w, spec + 1, size);
                    if (fok && f < best_f - tol.tie * scale) {
                        best_f = f;
                        for (int a = 0; a < m; a++) best_w[a] = w[a];
                    }
                }
                double sq = best_w[0] * best_w[0];
                for (int a = 1; a < m; a++) sq = sq + best_w[a] * best_w[a];
                mis[s * labels + l] = (best_f >= 0.0 || isnan(best_f)) ? best_f : 0.0;
                pur[s * labels + l] = tie_break * (1.0 - sq);
            }
        }
        Py_END_ALLOW_THREADS
    }
    return FINISH(all, ok);
}

static PyMethodDef methods[] = {
    {"costs", costs, METH_VARARGS, "Every sample's simplex least-squares misfit and purity over every candidate set."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_simplex_kernel", NULL, -1, methods};

PyMODINIT_FUNC PyInit__simplex_kernel(void) { return PyModule_Create(&module); }
