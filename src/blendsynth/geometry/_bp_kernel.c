/* Belief propagation's message updates (blendsynth.geometry.bp), compiled.
 *
 * The same float32 operations, in the same order, as the numpy path of
 * ``sequential_bp`` (``LabelSpace.min_convolve`` and the belief update), so the
 * messages and beliefs are bit for bit the same (tests/test_bp.py compares
 * them); built with -ffp-contract=off so no multiply-add is fused. Set sizes
 * 1 to 3 (the region search's: 1 to REGION_LEVELS); larger ones use the numpy path.
 * The GIL is released while it runs.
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
 * add_grouped(belief, delta, rows, n_labels)
 *   accumulate's sums with the grouping done here: belief[r] += the sum of delta[i] over the
 *   rows[i] == r, from zero in the order of i (a counting sort of rows, stable).
 *
 * add_each(belief, delta, rows, n_labels)
 *   belief[rows[i]] += delta[i] in order (as np.add.at does).
 *
 * region_messages(pre, out, src_region, dst_region, count, consts, set_size, M, ids_1, n_1, ..., ids_6, n_6)
 *   the region search's messages (regions._RegionMessages.send) for every row i of pre (D, M):
 *   out = the least of min pre + consts[0] and, for o = 1..n_k, the minima of pre over the
 *   sender's labels holding each o-subset of the receiver's label + consts[o]; minus its
 *   minimum. Level o: ids_o (R, M, C(n_k, o)) int32, each region's labels' o-subsets as ids
 *   below n_o shared by all regions (one id per o-subset), so a receiver's subsets are looked
 *   up among its sender's by id (a buffer of n_o minima, set back to infinity after each row).
 *   Row i is from region src_region[i] to dst_region[i]; only a region's first count[r] labels
 *   are real (the rest copies of the first: their messages are the first's). The levels past
 *   n_k are passed empty (any ids, n_o = 1).
 *
 * region_update(belief, m_all, cols, src, dst, rev, delta, moved, region, count, consts, set_size, M, ids_1, n_1, ..., ids_6, n_6)
 *   as messages() for the region search: for every column c in cols, a = belief[src[c]] -
 *   m_all[rev[c]], m = region_messages' row of a from region[src[c]] to region[dst[c]],
 *   delta[i] = m - m_all[c], m_all[c] = m, moved[i] = max |delta[i]|.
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

static PyObject *add_grouped(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer belief, delta, rows;
    Py_ssize_t L, n = 0;
    if (!PyArg_ParseTuple(args, "w*y*y*n", &belief, &delta, &rows, &L)) return NULL;
    Py_buffer *all[] = {&belief, &delta, &rows};
    int done = 0, bad = 0;
    if (whole(&belief, 4 * L, &n, "belief") && whole(&delta, 4 * L, NULL, "delta")) {
        const Py_ssize_t D = rows.len / 8;
        const int64_t *rw = rows.buf;
        float *bl = belief.buf;
        const float *de = delta.buf;
        int64_t *start = calloc((size_t)n + 1, sizeof(int64_t)), *at = malloc(sizeof(int64_t) * (size_t)(n + 1));
        int64_t *order = malloc(sizeof(int64_t) * (size_t)(D > 0 ? D : 1));
        float *sum = malloc(sizeof(float) * (size_t)(L + 1));
        if (delta.len != 4 * L * D) {
            PyErr_SetString(PyExc_ValueError, "delta: one row per receiver");
        } else if (!start || !at || !order || !sum) {
            PyErr_NoMemory();
        } else {
            Py_BEGIN_ALLOW_THREADS
            for (Py_ssize_t i = 0; i < D && !bad; i++) {
                bad = rw[i] < 0 || rw[i] >= n;
                if (!bad) start[rw[i] + 1]++;
            }
            if (!bad) {
                for (Py_ssize_t r = 0; r < n; r++) start[r + 1] += start[r];
                memcpy(at, start, sizeof(int64_t) * (size_t)(n + 1));
                for (Py_ssize_t i = 0; i < D; i++) order[at[rw[i]]++] = i; /* stable: message order within a receiver */
                for (Py_ssize_t r = 0; r < n; r++) {
                    if (start[r] == start[r + 1]) continue;
                    memset(sum, 0, sizeof(float) * (size_t)L);
                    for (int64_t j = start[r]; j < start[r + 1]; j++) {
                        const float *d = de + order[j] * L;
                        for (Py_ssize_t l = 0; l < L; l++) sum[l] += d[l];
                    }
                    float *b = bl + r * L;
                    for (Py_ssize_t l = 0; l < L; l++) b[l] += sum[l];
                }
            }
            Py_END_ALLOW_THREADS
            if (bad)
                PyErr_SetString(PyExc_ValueError, "a receiver out of range");
            else
                done = 1;
        }
        free(start);
        free(at);
        free(order);
        free(sum);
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

/* The region search's largest set size (its levels o = 1..n_k). */
#define REGION_LEVELS 6

/* The levels' ids (region_messages' ids_o and n_o) and the buffer of minima they share. */
typedef struct {
    const int32_t *ids[REGION_LEVELS];
    Py_ssize_t subs[REGION_LEVELS], nk, M, R;
    const float *c;
    float *mins;
    Py_ssize_t *kept; /* (M) the labels a level scatters */
} RegionLevels;

/* One region message: o_ (M) from a (M) of a sender in region rs with ms real labels to a receiver
 * in rd with md; the minima buffer is all infinity before and after. */
static void region_row(const RegionLevels *t, const float *a, float *o_, int64_t rs, int64_t rd, Py_ssize_t ms, Py_ssize_t md)
{
    const float *c = t->c;
    float *mins = t->mins;
    float amin = INFINITY;
    for (Py_ssize_t l = 0; l < ms; l++) /* a NaN is the minimum, as numpy's min(): its message is NaN throughout */
        if (a[l] < amin || a[l] != a[l]) amin = a[l];
    const float top = amin + c[0];
    for (Py_ssize_t l = 0; l < md; l++) o_[l] = top;
    /* a label with a + c[o] >= top gives no receiver less than top at level o, nor does any
     * label above it holding the same subset (rounding is monotone): it is left out. The
     * levels run from n_k down, as c[o] falls with o: a label left out of a level is left out
     * of every level below it, so each level's labels are the last's that still pass */
    Py_ssize_t kept = 0;
    for (Py_ssize_t o = t->nk; o >= 1; o--) {
        const Py_ssize_t C = t->subs[o - 1];
        const int32_t *sd = t->ids[o - 1] + rs * t->M * C, *rv = t->ids[o - 1] + rd * t->M * C;
        Py_ssize_t n = 0;
        if (o == t->nk) {
            for (Py_ssize_t l = 0; l < ms; l++)
                if (a[l] + c[o] < top) t->kept[n++] = l;
        } else {
            for (Py_ssize_t k = 0; k < kept; k++)
                if (a[t->kept[k]] + c[o] < top) t->kept[n++] = t->kept[k];
        }
        kept = n;
        if (!kept) break;
        for (Py_ssize_t k = 0; k < kept; k++) {
            const Py_ssize_t l = t->kept[k];
            for (Py_ssize_t j = 0; j < C; j++)
                if (a[l] < mins[sd[l * C + j]]) mins[sd[l * C + j]] = a[l];
        }
        for (Py_ssize_t q = 0; q < md; q++) {
            float g = mins[rv[q * C]];
            for (Py_ssize_t j = 1; j < C; j++) {
                const float v = mins[rv[q * C + j]];
                g = v < g ? v : g;
            }
            g += c[o];
            o_[q] = g < o_[q] ? g : o_[q];
        }
        for (Py_ssize_t k = 0; k < kept; k++)
            for (Py_ssize_t j = 0; j < C; j++) mins[sd[t->kept[k] * C + j]] = INFINITY;
    }
    float omin = INFINITY;
    for (Py_ssize_t l = 0; l < md; l++)
        if (o_[l] < omin) omin = o_[l];
    for (Py_ssize_t l = 0; l < md; l++) o_[l] -= omin;
    for (Py_ssize_t l = md; l < t->M; l++) o_[l] = o_[0];
}

/* C(n, k), small n. */
static Py_ssize_t binomial(Py_ssize_t n, Py_ssize_t k)
{
    Py_ssize_t r = 1;
    for (Py_ssize_t i = 1; i <= k; i++) r = r * (n - k + i) / i;
    return r;
}

/* Check the levels' buffers (R regions of M labels) and allocate the minima; 0 with an error set. */
static int region_levels(RegionLevels *t, Py_buffer *lv[REGION_LEVELS], const Py_ssize_t size[REGION_LEVELS], const float *c, Py_ssize_t nk,
                         Py_ssize_t M, Py_ssize_t R)
{
    Py_ssize_t most = 1;
    t->nk = nk, t->M = M, t->R = R, t->c = c, t->mins = NULL, t->kept = NULL;
    if (nk < 1 || nk > REGION_LEVELS) {
        PyErr_SetString(PyExc_ValueError, "set size must be 1 to 6");
        return 0;
    }
    for (Py_ssize_t o = 1; o <= REGION_LEVELS; o++) {
        t->ids[o - 1] = lv[o - 1]->buf;
        t->subs[o - 1] = o > nk ? 0 : binomial(nk, o);
        if (o <= nk && (size[o - 1] < 1 || lv[o - 1]->len != 4 * R * M * t->subs[o - 1])) {
            PyErr_SetString(PyExc_ValueError, "each level's ids one row of C(n_k, o) int32 ids per region and label");
            return 0;
        }
        if (o <= nk && size[o - 1] > most) most = size[o - 1];
    }
    t->mins = malloc(sizeof(float) * (size_t)most);
    t->kept = malloc(sizeof(Py_ssize_t) * (size_t)(M > 0 ? M : 1));
    if (!t->mins || !t->kept) {
        free(t->mins);
        free(t->kept);
        PyErr_NoMemory();
        return 0;
    }
    for (Py_ssize_t j = 0; j < most; j++) t->mins[j] = INFINITY;
    return 1;
}

/* Free the minima; 1, or 0 with a ValueError (what) when a row was out of range (bad). */
static int region_done(RegionLevels *t, int bad, const char *what)
{
    free(t->mins);
    free(t->kept);
    if (bad) PyErr_SetString(PyExc_ValueError, what);
    return !bad;
}

static PyObject *region_messages(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer pre, out, rsb, rdb, cnt, cst, s1, s2, s3, s4, s5, s6;
    Py_ssize_t nk, M, size[REGION_LEVELS];
    if (!PyArg_ParseTuple(args, "y*w*y*y*y*y*nny*ny*ny*ny*ny*ny*n", &pre, &out, &rsb, &rdb, &cnt, &cst, &nk, &M, &s1, &size[0], &s2, &size[1], &s3,
                          &size[2], &s4, &size[3], &s5, &size[4], &s6, &size[5]))
        return NULL;
    Py_buffer *all[] = {&pre, &out, &rsb, &rdb, &cnt, &cst, &s1, &s2, &s3, &s4, &s5, &s6}, *lv[REGION_LEVELS] = {&s1, &s2, &s3, &s4, &s5, &s6};
    int done = 0, bad = 0;
    Py_ssize_t rows = 0;
    const Py_ssize_t R = cnt.len / 8;
    RegionLevels t;
    int ok = whole(&pre, 4 * M, &rows, "pre") && whole(&out, 4 * M, NULL, "out") && whole(&cnt, 8, NULL, "count");
    if (ok && (out.len != pre.len || rsb.len != 8 * rows || rdb.len != 8 * rows || cst.len != 4 * (nk + 1))) {
        PyErr_SetString(PyExc_ValueError, "out the shape of pre, one sender and receiver region per row, n_k + 1 constants");
        ok = 0;
    }
    if (ok && region_levels(&t, lv, size, cst.buf, nk, M, R)) {
        const float *pr = pre.buf;
        const int64_t *rs = rsb.buf, *rd = rdb.buf, *ct = cnt.buf;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t i = 0; i < rows && !bad; i++) {
            bad = rs[i] < 0 || rs[i] >= R || rd[i] < 0 || rd[i] >= R;
            if (!bad) region_row(&t, pr + i * M, (float *)out.buf + i * M, rs[i], rd[i], ct[rs[i]] < M ? ct[rs[i]] : M, ct[rd[i]] < M ? ct[rd[i]] : M);
        }
        Py_END_ALLOW_THREADS
        done = region_done(&t, bad, "a row's sender or receiver region is not one of the count's");
    }
    return FINISH(all, done);
}

static PyObject *region_update(PyObject *self, PyObject *args)
{
    (void)self;
    Py_buffer belief, m_all, cols, src, dst, rev, delta, moved, reg, cnt, cst, s1, s2, s3, s4, s5, s6;
    Py_ssize_t nk, M, size[REGION_LEVELS];
    if (!PyArg_ParseTuple(args, "y*w*y*y*y*y*w*w*y*y*y*nny*ny*ny*ny*ny*ny*n", &belief, &m_all, &cols, &src, &dst, &rev, &delta, &moved, &reg, &cnt,
                          &cst, &nk, &M, &s1, &size[0], &s2, &size[1], &s3, &size[2], &s4, &size[3], &s5, &size[4], &s6, &size[5]))
        return NULL;
    Py_buffer *all[] = {&belief, &m_all, &cols, &src, &dst, &rev, &delta, &moved, &reg, &cnt, &cst, &s1, &s2, &s3, &s4, &s5, &s6};
    Py_buffer *lv[REGION_LEVELS] = {&s1, &s2, &s3, &s4, &s5, &s6};
    int done = 0, bad = 0;
    Py_ssize_t n = 0, n_msg = 0;
    const Py_ssize_t R = cnt.len / 8, rows = cols.len / 8;
    RegionLevels t;
    int ok = whole(&belief, 4 * M, &n, "belief") && whole(&m_all, 4 * M, &n_msg, "m_all") && whole(&delta, 4 * M, NULL, "delta");
    if (ok && (delta.len != 4 * M * rows || moved.len != 4 * rows || src.len != 8 * n_msg || dst.len != 8 * n_msg || rev.len != 8 * n_msg ||
               reg.len != 8 * n || cst.len != 4 * (nk + 1))) {
        PyErr_SetString(PyExc_ValueError, "delta and moved one row per column, src/dst/rev one per message, a region per sample, n_k + 1 constants");
        ok = 0;
    }
    float *a = ok ? malloc(sizeof(float) * (size_t)(2 * M)) : NULL;
    if (ok && !a) {
        PyErr_NoMemory();
        ok = 0;
    }
    if (ok && region_levels(&t, lv, size, cst.buf, nk, M, R)) {
        const float *bl = belief.buf;
        const int64_t *cl = cols.buf, *sr = src.buf, *ds = dst.buf, *rv = rev.buf, *rg = reg.buf, *ct = cnt.buf;
        float *ma = m_all.buf, *de = delta.buf, *mo = moved.buf, *o_ = a + M;
        Py_BEGIN_ALLOW_THREADS
        for (Py_ssize_t i = 0; i < rows && !bad; i++) {
            const int64_t c = cl[i];
            bad = c < 0 || c >= n_msg || sr[c] < 0 || sr[c] >= n || ds[c] < 0 || ds[c] >= n || rv[c] < 0 || rv[c] >= n_msg;
            if (bad) break;
            const int64_t rs = rg[sr[c]], rd = rg[ds[c]];
            bad = rs < 0 || rs >= R || rd < 0 || rd >= R;
            if (bad) break;
            const float *bs = bl + sr[c] * M, *mr = ma + rv[c] * M;
            for (Py_ssize_t l = 0; l < M; l++) a[l] = bs[l] - mr[l];
            region_row(&t, a, o_, rs, rd, ct[rs] < M ? ct[rs] : M, ct[rd] < M ? ct[rd] : M);
            float *mc = ma + c * M, *dr = de + i * M, most = 0.0f;
            for (Py_ssize_t l = 0; l < M; l++) {
                float d = o_[l] - mc[l];
                mc[l] = o_[l];
                dr[l] = d;
                d = fabsf(d);
                if (d > most || d != d) most = d; /* NaN as numpy's max() */
            }
            mo[i] = most;
        }
        Py_END_ALLOW_THREADS
        done = region_done(&t, bad, "a column, sample or region out of range");
    }
    free(a);
    return FINISH(all, done);
}

static PyMethodDef methods[] = {
    {"messages", messages, METH_VARARGS, "One group's message updates (see the file's comment)."},
    {"accumulate", accumulate, METH_VARARGS, "Beliefs += the summed deltas of each receiver."},
    {"add_each", add_each, METH_VARARGS, "Beliefs += each delta in turn."},
    {"add_grouped", add_grouped, METH_VARARGS, "Beliefs += each receiver's summed deltas, grouped here (see the file's comment)."},
    {"region_messages", region_messages, METH_VARARGS, "The region search's messages (see the file's comment)."},
    {"region_update", region_update, METH_VARARGS, "The region search's message updates in place (see the file's comment)."},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_bp_kernel", "Compiled message updates of sequential BP.", -1, methods, NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__bp_kernel(void) { return PyModule_Create(&module); }
