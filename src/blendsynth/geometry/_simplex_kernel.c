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
 *
 * transition_costs(gram, linear, constant, subsets, m, misfit, purity, feasibility_tol, singular_tol, tie_tol,
 *                  purity_tie_break, moments, T, levers, cost, degenerate_plane)
 *   the same on each (sample, set) form reduced by the transition term
 *   (blendsynth.geometry.transitions.reduce_forms: same operations, same order);
 *   moments (S, K, 3, 3), T (S, 3, 3), levers (S, K, 3) float64, cost > 0 finite.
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

/* One (sample, set) problem: the minimum (>= 0) and purity of its simplex least squares. */
static void set_cost(const double g[3][3], const double lin[3], double c, int m, const Tolerances *tol, double tie_break,
                     double *mis, double *pur)
{
    double diag_max = -INFINITY, lin_max = -INFINITY;
    for (int a = 0; a < m; a++) {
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
        int fok = face(g, lin, m, spec + 1, size, scale, tol, w);
        double f = objective(g, lin, c, w, spec + 1, size);
        if (fok && f < best_f - tol->tie * scale) {
            best_f = f;
            for (int a = 0; a < m; a++) best_w[a] = w[a];
        }
    }
    double sq = best_w[0] * best_w[0];
    for (int a = 1; a < m; a++) sq = sq + best_w[a] * best_w[a];
    *mis = (best_f >= 0.0 || isnan(best_f)) ? best_f : 0.0;
    *pur = tie_break * (1.0 - sq);
}

/* The arguments both entry points share, checked; 0 with the error set if they do not fit. */
typedef struct {
    Py_buffer gram, linear, constant, subsets, misfit, purity;
    Py_ssize_t m, s_count, k, labels;
    Tolerances tol;
    double tie_break;
} Problem;

static int check_problem(Problem *p)
{
    int ok = 1;
    p->s_count = p->constant.len / 8;
    p->k = 0;
    p->labels = 0;
    if (p->m < 1 || p->m > 3 || p->s_count <= 0 || p->linear.len % (8 * p->s_count) != 0) ok = 0;
    if (ok) {
        p->k = p->linear.len / 8 / p->s_count;
        p->labels = p->subsets.len / (8 * p->m);
        ok = p->k >= p->m && p->gram.len == 8 * p->s_count * p->k * p->k && p->subsets.len == 8 * p->m * p->labels
             && p->misfit.len == 8 * p->s_count * p->labels && p->purity.len == 8 * p->s_count * p->labels;
    }
    const int64_t *sets = p->subsets.buf;
    if (!ok) {
        PyErr_SetString(PyExc_ValueError, "costs: inconsistent sizes (or set size not 1 to 3)");
        return 0;
    }
    for (Py_ssize_t l = 0; l < p->labels * p->m; l++)
        if (sets[l] < 0 || sets[l] >= p->k) ok = 0;
    if (!ok) PyErr_SetString(PyExc_IndexError, "costs: a candidate set names a character outside 0..K-1");
    return ok;
}

/* The set's plain form out of the sample's (K, K) Gram matrix and (K,) linear part. */
static void gather(const double *gs, const double *ls, Py_ssize_t k, const int64_t *set, int m, double g[3][3], double lin[3])
{
    for (int a = 0; a < m; a++) {
        for (int b = 0; b < m; b++) g[a][b] = gs[set[a] * k + set[b]];
        lin[a] = ls[set[a]];
    }
}

static PyObject *costs(PyObject *self, PyObject *args)
{
    (void)self;
    Problem p;
    if (!PyArg_ParseTuple(args, "y*y*y*y*nw*w*dddd", &p.gram, &p.linear, &p.constant, &p.subsets, &p.m, &p.misfit,
                          &p.purity, &p.tol.feasibility, &p.tol.singular, &p.tol.tie, &p.tie_break))
        return NULL;
    Py_buffer *all[] = {&p.gram, &p.linear, &p.constant, &p.subsets, &p.misfit, &p.purity};
    int ok = check_problem(&p);
    if (ok) {
        const double *gr = p.gram.buf, *li = p.linear.buf, *co = p.constant.buf;
        const int64_t *sets = p.subsets.buf;
        double *mis = p.misfit.buf, *pur = p.purity.buf;
        Py_ssize_t k = p.k, labels = p.labels;
        int m = (int)p.m;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t s = 0; s < p.s_count; s++) {
            for (Py_ssize_t l = 0; l < labels; l++) {
                double g[3][3], lin[3];
                gather(gr + s * k * k, li + s * k, k, sets + l * m, m, g, lin);
                set_cost(g, lin, co[s], m, &p.tol, p.tie_break, mis + s * labels + l, pur + s * labels + l);
            }
        }
        Py_END_ALLOW_THREADS
    }
    return FINISH(all, ok);
}

/* ---- the transition term (blendsynth.geometry.transitions.reduce_forms, the same operations in the same order) */

static void product(const double a[3][3], const double b[3][3], double out[3][3])
{
    for (int c = 0; c < 3; c++)
        for (int e = 0; e < 3; e++) out[c][e] = (a[c][0] * b[0][e] + a[c][1] * b[1][e]) + a[c][2] * b[2][e];
}

static double frobenius(const double a[3][3], const double b[3][3])
{
    double total = a[0][0] * b[0][0];
    for (int c = 0; c < 3; c++)
        for (int d = 0; d < 3; d++)
            if (c || d) total = total + a[c][d] * b[c][d];
    return total;
}

static double dot3(const double *u, const double *v) { return (u[0] * v[0] + u[1] * v[1]) + u[2] * v[2]; }

static void rank_one(const double *u, double n, double pi[3][3])
{
    double inv = n > 0 ? 1.0 / n : 0.0;
    for (int c = 0; c < 3; c++)
        for (int d = 0; d < 3; d++) pi[c][d] = (u[c] * u[d]) * inv;
}

/* Pi of the set's position differences (x: m rows of 3); 0 when m == 1. */
static int projector(const double x[3][3], int m, double degenerate, double pi[3][3])
{
    if (m == 1) return 0;
    double d1[3], d2[3];
    for (int c = 0; c < 3; c++) d1[c] = x[0][c] - x[m - 1][c];
    double n11 = dot3(d1, d1);
    if (m == 2) {
        rank_one(d1, n11, pi);
        return 1;
    }
    for (int c = 0; c < 3; c++) d2[c] = x[1][c] - x[2][c];
    double n12 = dot3(d1, d2), n22 = dot3(d2, d2);
    double det = n11 * n22 - n12 * n12;
    if (det > degenerate * (n11 * n22)) {
        double inv = 1.0 / det;
        for (int c = 0; c < 3; c++)
            for (int d = 0; d < 3; d++)
                pi[c][d] = ((n22 * (d1[c] * d1[d]) - n12 * (d1[c] * d2[d] + d2[c] * d1[d])) + n11 * (d2[c] * d2[d])) * inv;
    } else if (n11 >= n22) {
        rank_one(d1, n11, pi);
    } else {
        rank_one(d2, n22, pi);
    }
    return 1;
}

/* What every set of one sample shares: T'^-1 (zero where the sample has no target edges), each
 * character's M_k T'^-1 (mt: K x 9) and T T'^-1 (tt). */
static void sample_terms(const double *mk, const double *t, Py_ssize_t k, double cost, double tm[3][3], double *mt,
                         double tt[3][3])
{
    double ti[3][3];
    for (int p = 0; p < 3; p++)
        for (int q = 0; q < 3; q++) tm[p][q] = t[p * 3 + q];
    double trace = (tm[0][0] + tm[1][1]) + tm[2][2];
    int live = trace > 0;
    double tau = (cost * trace) / 3.0;
    double a = tm[0][0] + tau, b = tm[0][1], cc = tm[0][2], d = tm[1][1] + tau, e = tm[1][2], f = tm[2][2] + tau;
    double c00 = d * f - e * e, c01 = cc * e - b * f, c02 = b * e - cc * d;
    double c11 = a * f - cc * cc, c12 = b * cc - a * e, c22 = a * d - b * b;
    double det = (a * c00 + b * c01) + cc * c02;
    if (!live) det = 1.0;
    const double cof[3][3] = {{c00, c01, c02}, {c01, c11, c12}, {c02, c12, c22}};
    for (int p = 0; p < 3; p++)
        for (int q = 0; q < 3; q++) ti[p][q] = live ? cof[p][q] / det : 0.0;
    for (Py_ssize_t i = 0; i < k; i++) {
        double m[3][3], out[3][3];
        for (int p = 0; p < 3; p++)
            for (int q = 0; q < 3; q++) m[p][q] = mk[i * 9 + p * 3 + q];
        product((const double(*)[3])m, (const double(*)[3])ti, out);
        for (int p = 0; p < 3; p++)
            for (int q = 0; q < 3; q++) mt[i * 9 + p * 3 + q] = out[p][q];
    }
    product((const double(*)[3])tm, (const double(*)[3])ti, tt);
}

/* In place: the reduced form of one (sample, set) problem. mk: the sample's (K, 3, 3) moments, mt their
 * M_k T'^-1, tm its T, tt its T T'^-1; xs: its (K, 3) levers. */
static void reduce_form(double g[3][3], double lin[3], double *c, int m, const int64_t *set, const double *mk,
                        const double *mt, const double tm[3][3], const double tt[3][3], const double *xs, double degenerate)
{
    double x[3][3], pi[3][3];
    for (int a = 0; a < m; a++)
        for (int q = 0; q < 3; q++) x[a][q] = xs[set[a] * 3 + q];
    if (!projector(x, m, degenerate, pi)) return;
    double mats[3][3][3], pk[3][3][3];
    for (int i = 0; i < m; i++) {
        double mti[3][3];
        for (int p = 0; p < 3; p++)
            for (int q = 0; q < 3; q++) {
                mats[i][p][q] = mk[set[i] * 9 + p * 3 + q];
                mti[p][q] = mt[set[i] * 9 + p * 3 + q];
            }
        product((const double(*)[3])pi, (const double(*)[3])mti, pk[i]);
    }
    for (int i = 0; i < m; i++) {
        for (int j = i; j < m; j++) {
            double v = g[i][j] - frobenius((const double(*)[3])pk[i], (const double(*)[3])mats[j]);
            g[i][j] = v;
            g[j][i] = v;
        }
        lin[i] = lin[i] - frobenius((const double(*)[3])pk[i], tm);
    }
    double ptt[3][3];
    product((const double(*)[3])pi, tt, ptt);
    *c = *c - frobenius((const double(*)[3])ptt, tm);
}

static PyObject *transition_costs(PyObject *self, PyObject *args)
{
    (void)self;
    Problem p;
    Py_buffer moments, tmom, lever;
    double cost, degenerate;
    if (!PyArg_ParseTuple(args, "y*y*y*y*nw*w*ddddy*y*y*dd", &p.gram, &p.linear, &p.constant, &p.subsets, &p.m,
                          &p.misfit, &p.purity, &p.tol.feasibility, &p.tol.singular, &p.tol.tie, &p.tie_break, &moments,
                          &tmom, &lever, &cost, &degenerate))
        return NULL;
    Py_buffer *all[] = {&p.gram, &p.linear, &p.constant, &p.subsets, &p.misfit, &p.purity, &moments, &tmom, &lever};
    int ok = check_problem(&p);
    if (ok && (moments.len != 8 * 9 * p.s_count * p.k || tmom.len != 8 * 9 * p.s_count || lever.len != 8 * 3 * p.s_count * p.k
               || !(cost > 0) || !isfinite(cost))) {
        PyErr_SetString(PyExc_ValueError, "transition_costs: moments (S, K, 3, 3), T (S, 3, 3), levers (S, K, 3), cost > 0 finite");
        ok = 0;
    }
    if (ok) {
        const double *gr = p.gram.buf, *li = p.linear.buf, *co = p.constant.buf;
        const double *mo = moments.buf, *tt = tmom.buf, *lv = lever.buf;
        const int64_t *sets = p.subsets.buf;
        double *mis = p.misfit.buf, *pur = p.purity.buf;
        Py_ssize_t k = p.k, labels = p.labels;
        int m = (int)p.m;
        double *mt = PyMem_RawMalloc(sizeof(double) * 9 * (size_t)k);
        if (!mt) {
            PyErr_NoMemory();
            ok = 0;
        } else {
            Py_BEGIN_ALLOW_THREADS
            for (Py_ssize_t s = 0; s < p.s_count; s++) {
                double tm[3][3], ttm[3][3];
                sample_terms(mo + s * k * 9, tt + s * 9, k, cost, tm, mt, ttm);
                for (Py_ssize_t l = 0; l < labels; l++) {
                    double g[3][3], lin[3], c = co[s];
                    const int64_t *set = sets + l * m;
                    gather(gr + s * k * k, li + s * k, k, set, m, g, lin);
                    reduce_form(g, lin, &c, m, set, mo + s * k * 9, mt, (const double(*)[3])tm, (const double(*)[3])ttm,
                                lv + s * k * 3, degenerate);
                    set_cost(g, lin, c, m, &p.tol, p.tie_break, mis + s * labels + l, pur + s * labels + l);
                }
            }
            Py_END_ALLOW_THREADS
            PyMem_RawFree(mt);
        }
    }
    return FINISH(all, ok);
}

static PyMethodDef methods[] = {
    {"costs", costs, METH_VARARGS, "Every sample's simplex least-squares misfit and purity over every candidate set."},
    {"transition_costs", transition_costs, METH_VARARGS, "The same, on the forms the transition term reduces."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_simplex_kernel", NULL, -1, methods};

PyMODINIT_FUNC PyInit__simplex_kernel(void) { return PyModule_Create(&module); }
