/* One hidden layer and the actor/critic heads, forward and gradient, in one pass.

   out = b2 + act(b1 + x W1) W2 for each of K stacked members, act the ANN's
   ELU or one tick of the SNN's LIF neurons (lif_t below), where
     x   [K, B, D]  (the observation: no gradient is formed for it)
     W1  [K, D, H], b1 [K, H]     the hidden layer, H a multiple of 8
     W2t [K, O, H], b2 [K, O]     the heads, transposed so that a row is contiguous
     out [K, B, O]
   The heads variant (fused_heads_*) takes the hidden layer's pre-activation
   z = b1 + x W1 [K, B, H] as given (a matmul's output, for a net with many
   inputs or several layers) and computes out = b2 + act(z) W2 and, in the
   backward, dL/dz [K, B, H] and the heads' weight gradients: the kernel then
   replaces the activation, its gradient and the skinny head products.
   The backward recomputes the hidden activation instead of reading a stored
   [K, B, H] one, so neither direction ever writes a [B, H] tensor: the
   unfused layer makes about ten passes over such a tensor per minibatch, and
   for a wide layer on few inputs (Cartpole's [2048]: D 4, O 2) those passes,
   not the FLOPs, were its cost (docs/performance.md).

   Written with GCC/Clang vector extensions (8 float lanes), with AVX2/FMA
   and NEON intrinsics for the few operations the extensions lack, and
   built (runners/fused_layer.py) with -ffp-contract=off: every product and
   sum is rounded as written, a multiply-add is fused exactly where fma8 says
   so (a correctly rounded fmaf on a target without one), and the one
   reduction across lanes (hsum) has a fixed order. So the bits depend on
   this code alone, not on the ISA or the compiler's choices. Rows are taken
   in blocks of ROWS and the hidden units in tiles of 8 lanes, with each
   tile's weights and gradient accumulators held in registers across a block;
   within a block, GROUP rows at a time, so that the first layer's sums and
   its weight gradient run as independent chains (the same bits as one row
   at a time: each sum still takes its terms in the same order). The heads'
   forward and backward from a given z hold no first layer, so they take a
   row at a time (z and the membrane in memory order), the forward with the
   row's head sums in registers, the backward with its output gradients. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#elif defined(__ARM_NEON) && defined(__aarch64__)
#include <arm_neon.h>
#endif

typedef float v8f __attribute__((vector_size(32)));
typedef int32_t v8i __attribute__((vector_size(32)));

#define ROWS 256
#define MAX_D 512
#define MAX_O 64

static inline v8f load8(const float *p) { v8f v; memcpy(&v, p, sizeof v); return v; }
static inline void store8(float *p, v8f v) { memcpy(p, &v, sizeof v); }
static inline v8f splat(float a) { return (v8f){a, a, a, a, a, a, a, a}; }
/* Lanes of a where mask is set, else of b. */
static inline v8f select8(v8i mask, v8f a, v8f b) {
#if defined(__AVX2__) && defined(__FMA__)
    return (v8f)_mm256_blendv_ps((__m256)b, (__m256)a, (__m256)mask);
#else
    return (v8f)((mask & (v8i)a) | (~mask & (v8i)b));
#endif
}
/* a * b + c with one rounding, the same in every branch. */
static inline v8f fma8(v8f a, v8f b, v8f c) {
#if defined(__AVX2__) && defined(__FMA__)
    return (v8f)_mm256_fmadd_ps((__m256)a, (__m256)b, (__m256)c);
#elif defined(__ARM_NEON) && defined(__aarch64__)
    float32x4_t a0, a1, b0, b1, c0, c1;
    memcpy(&a0, &a, 16); memcpy(&a1, (char *)&a + 16, 16);
    memcpy(&b0, &b, 16); memcpy(&b1, (char *)&b + 16, 16);
    memcpy(&c0, &c, 16); memcpy(&c1, (char *)&c + 16, 16);
    c0 = vfmaq_f32(c0, a0, b0); c1 = vfmaq_f32(c1, a1, b1);
    v8f r; memcpy(&r, &c0, 16); memcpy((char *)&r + 16, &c1, 16);
    return r;
#else
    v8f r;
    for (int i = 0; i < 8; ++i) r[i] = fmaf(a[i], b[i], c[i]);
    return r;
#endif
}
/* max(a, b) and min(a, b), b where a is NaN (as x86's maxps/minps). */
static inline v8f max8(v8f a, v8f b) {
#if defined(__AVX2__) && defined(__FMA__)
    return (v8f)_mm256_max_ps((__m256)a, (__m256)b);
#else
    return select8(a > b, a, b);
#endif
}
static inline v8f min8(v8f a, v8f b) {
#if defined(__AVX2__) && defined(__FMA__)
    return (v8f)_mm256_min_ps((__m256)a, (__m256)b);
#else
    return select8(a < b, a, b);
#endif
}
static inline float hsum(v8f v) {
    /* A fixed pairwise order, so the result does not depend on the vector width the compiler maps to. */
    return ((v[0] + v[4]) + (v[2] + v[6])) + ((v[1] + v[5]) + (v[3] + v[7]));
}

/* exp(z) for z <= 0 (Cephes' expf: z = n ln2 + r, |r| <= ln2 / 2, a degree-5
   polynomial for exp(r), then 2^n through the exponent bits); within 2 ulp. */
static inline v8f exp_nonpos(v8f z) {
    z = max8(z, splat(-87.33654f));
    const v8f magic = splat(12582912.0f); /* 1.5 * 2^23: adding it rounds to an integer */
    v8f t = fma8(z, splat(1.44269504088896341f), magic);
    v8i n = (v8i)t - (v8i)magic;
    v8f fn = t - magic;
    v8f r = fma8(fn, splat(-0.693359375f), z);
    r = fma8(fn, splat(2.12194440e-4f), r);
    v8f p = splat(1.9875691500e-4f);
    p = fma8(p, r, splat(1.3981999507e-3f));
    p = fma8(p, r, splat(8.3334519073e-3f));
    p = fma8(p, r, splat(4.1665795894e-2f));
    p = fma8(p, r, splat(1.6666665459e-1f));
    p = fma8(p, r, splat(5.0000001201e-1f));
    p = fma8(p, r * r, r) + splat(1.0f);
    v8i scale = (n + 127) << 23;
    return p * (v8f)scale;
}

/* The hidden tile's activation h = elu(z) and its derivative dh/dz. */
static inline v8f elu_tile(v8f z, v8f *slope) {
    v8i pos = z > splat(0.0f);
    v8f e = exp_nonpos(min8(z, splat(0.0f)));
    if (slope) *slope = select8(pos, splat(1.0f), e);
    return select8(pos, z, e - splat(1.0f));
}

static inline v8f hidden(const float *xn, const v8f *w1, v8f b1, int D) {
    v8f z = b1;
    for (int d = 0; d < D; ++d) z = fma8(splat(xn[d]), w1[d], z);
    return z;
}

/* hidden() of m <= GROUP consecutive rows (D apart) into z[0..m). A row's
   sum is one chain of D dependent multiply-adds; GROUP rows side by side
   make GROUP independent chains, so that with many inputs (the Ant's 60)
   the multiply-adds run at the unit's rate instead of its latency. Each
   row's chain, and so its bits, is hidden()'s. */
#define GROUP 8
static inline __attribute__((always_inline)) void hidden_group(const float *xn, const v8f *w1, v8f b1, const int D,
                                                                int m, v8f *z) {
    if (m < GROUP) {
        for (int i = 0; i < m; ++i) z[i] = hidden(xn + (int64_t)i * D, w1, b1, D);
        return;
    }
    v8f z0 = b1, z1 = b1, z2 = b1, z3 = b1, z4 = b1, z5 = b1, z6 = b1, z7 = b1;
    for (int d = 0; d < D; ++d) {
        v8f w = w1[d];
        z0 = fma8(splat(xn[d]), w, z0);
        z1 = fma8(splat(xn[D + d]), w, z1);
        z2 = fma8(splat(xn[2 * D + d]), w, z2);
        z3 = fma8(splat(xn[3 * D + d]), w, z3);
        z4 = fma8(splat(xn[4 * D + d]), w, z4);
        z5 = fma8(splat(xn[5 * D + d]), w, z5);
        z6 = fma8(splat(xn[6 * D + d]), w, z6);
        z7 = fma8(splat(xn[7 * D + d]), w, z7);
    }
    z[0] = z0; z[1] = z1; z[2] = z2; z[3] = z3; z[4] = z4; z[5] = z5; z[6] = z6; z[7] = z7;
}

/* Up to this many inputs (Cartpole's 4) the SNN's whole layer takes a row at a time, forward
   and backward, as the heads from a given z do: its membrane, a slice of the state with rows a
   state's width apart, is then read in memory order instead of one tile of every row of a
   block per pass, which the hardware does not prefetch (8192 rows, widths 256 and 2048: a
   rollout step's forward 2.2-2.8x and an update's forward + backward 1.3-1.7x faster,
   bench_fused_kernel). The ANN reads no membrane, and its backward is faster with the blocked
   loop's accumulators in registers; with more inputs, so is the SNN's (the row groups' first
   layer). */
#define ROW_INPUTS 8
/* Whether a call takes the row-at-a-time loops (forward_member, backward_rows). */
#define ROW_PATH(PRE, D, lif) ((PRE) || ((lif) && (D) <= ROW_INPUTS))

/* The SNN's LIF settings and extra operands; NULL for the ANN. With the
   previous membrane v_prev [K, B, H] given as data (rows v_row apart within a
   member, members v_member apart: a slice of the state):
     v = decay * v_prev * (1 - s_prev) + z   (hard reset; soft:
         decay * v_prev - threshold * s_prev + z), s_prev = [v_prev > threshold]
     s = [v - threshold > 0]
   and s takes the place of the ANN's elu(z). The backward passes the gradient
   through the spike's surrogate only: the new membrane carries none (a
   rollout step, or an update with one step per sequence). v_new, when given,
   receives v [K, B, H] contiguous; spikes, when given, each member's count. */
typedef struct {
    const float *v_prev;
    int64_t v_member, v_row;
    float decay, threshold, width;
    int hard, kind;
    float *v_new;
    double *spikes;
} lif_t;

enum { RECTANGULAR = 0, POLYNOMIAL = 1 };

static inline v8f step8(v8f u) { return select8(u > splat(0.0f), splat(1.0f), splat(0.0f)); }

static inline v8f lif_tile(v8f z, v8f vp, const lif_t *c) {
    v8f one = splat(1.0f), s_prev = step8(vp - splat(c->threshold));
    if (c->hard) return splat(c->decay) * vp * (one - s_prev) + z;
    return splat(c->decay) * vp - splat(c->threshold) * s_prev + z;
}

static inline v8f surrogate_tile(v8f u, const lif_t *c) {
    v8f au = max8(u, -u);
    /* The step is exactly 0 or 1, so times the rounded 1 / width it is the same as divided by the
       width, without a vector division per tile. */
    if (c->kind == RECTANGULAR)
        return step8(splat(c->width / 2) - au) * splat(1.0f / c->width);
    float sa = sqrtf(c->width);
    return (splat(sa / 2) - splat(c->width) * au / splat(4.0f)) * step8(splat(2 / sa) - au);
}

/* The activation of one tile of row n: elu(z), or the LIF's spikes (writing
   the membrane to *v); with slope, its derivative (the surrogate's). */
static inline __attribute__((always_inline)) v8f activation(v8f z, const lif_t *lif, int64_t n, int j,
                                                            v8f *slope, v8f *v) {
    if (!lif) return elu_tile(z, slope);
    v8f vn = lif_tile(z, load8(lif->v_prev + n * lif->v_row + j), lif);
    if (v) *v = vn;
    if (slope) *slope = surrogate_tile(vn - splat(lif->threshold), lif);
    return step8(vn - splat(lif->threshold));
}

/* One member's forward; always inlined, so that the calls below with constant
   PRE, D, O and lif compile into loops unrolled over inputs and outputs.
   With PRE, x is the pre-activation z [B, H] itself (D 0, W1 and b1 unused). */
static inline __attribute__((always_inline)) void forward_member(
        const int PRE, int B, const int D, int H, const int O, const float *x, const float *W1, const float *b1,
        const float *W2t, const float *b2, float *out, v8f *acc, const lif_t *lif, float *v_new, double *spikes) {
    v8f w1[MAX_D], w2[MAX_O];
    double count = 0.0;
    if (ROW_PATH(PRE, D, lif)) {
        /* A row at a time, its O head sums in registers across the tiles (each takes the tiles in
           order, as the blocked loop below would), and the row's first-layer sum for each tile by
           hidden()'s chain with the weights from cache. A spike count is a sum of integers below
           2^24, exact in any order. */
        for (int64_t n = 0; n < B; ++n) {
            v8f a[MAX_O], fired = splat(0.0f);
            for (int o = 0; o < O; ++o) a[o] = splat(0.0f);
            const float *xn = x + n * D;
            for (int j = 0; j < H; j += 8) {
                v8f zj;
                if (PRE) zj = load8(x + n * H + j);
                else {
                    zj = load8(b1 + j);
                    for (int d = 0; d < D; ++d) zj = fma8(splat(xn[d]), load8(W1 + (int64_t)d * H + j), zj);
                }
                v8f v, h = activation(zj, lif, n, j, 0, &v);
                if (v_new) store8(v_new + n * H + j, v);
                if (spikes) fired = fired + h;
                for (int o = 0; o < O; ++o) a[o] = fma8(h, load8(W2t + (int64_t)o * H + j), a[o]);
            }
            if (spikes) count += hsum(fired);
            for (int o = 0; o < O; ++o) out[n * O + o] = hsum(a[o]) + b2[o];
        }
        if (spikes) *spikes = count;
        return;
    }
    for (int n0 = 0; n0 < B; n0 += ROWS) {
        int rows = B - n0 < ROWS ? B - n0 : ROWS;
        memset(acc, 0, sizeof(v8f) * rows * O);
        for (int j = 0; j < H; j += 8) {
            for (int d = 0; d < D; ++d) w1[d] = load8(W1 + (int64_t)d * H + j);
            for (int o = 0; o < O; ++o) w2[o] = load8(W2t + (int64_t)o * H + j);
            v8f bj = load8(b1 + j), fired = splat(0.0f);
            for (int r0 = 0; r0 < rows; r0 += GROUP) {
                int m = rows - r0 < GROUP ? rows - r0 : GROUP;
                v8f zs[GROUP];
                hidden_group(x + (n0 + r0) * (int64_t)D, w1, bj, D, m, zs);
                for (int i = 0; i < m; ++i) {
                    int r = r0 + i;
                    int64_t n = n0 + r;
                    v8f v, h = activation(zs[i], lif, n, j, 0, &v);
                    if (v_new) store8(v_new + n * H + j, v);
                    if (spikes) fired = fired + h; /* at most ROWS per lane: exact in float */
                    for (int o = 0; o < O; ++o) acc[r * O + o] = fma8(h, w2[o], acc[r * O + o]);
                }
            }
            if (spikes) count += hsum(fired);
        }
        for (int r = 0; r < rows; ++r)
            for (int o = 0; o < O; ++o)
                out[(int64_t)(n0 + r) * O + o] = hsum(acc[r * O + o]) + b2[o];
    }
    if (spikes) *spikes = count;
}

/* The backward a row at a time (ROW_PATH): the heads' from a given pre-activation (PRE: x is
   z [B, H], and dW1 receives dL/dz [B, H]) and the SNN's whole layer at few inputs. The row's
   inputs and output gradients stay in registers, the weights come from cache (the first
   layer's sums by hidden()'s chain), and the weight gradients' partial sums of a block of ROWS
   rows sit in part ([O, H] dW2t's rows, then without PRE [D, H] dW1's and [H] db1), added to
   the gradients after the block. z, the membrane and dz stream through in memory order. Every
   sum takes its terms in the blocked loop's order (dh over the outputs; a block's partial over
   its rows, then added to the gradient), so the bits are the same. */
static inline __attribute__((always_inline)) void backward_rows(
        const int PRE, int B, const int D, int H, const int O, const float *x, const float *W1, const float *b1,
        const float *W2t, const float *g, float *dW1, float *db1, float *dW2t, const lif_t *lif, float *part) {
    float *p2 = part, *p1 = part + (int64_t)O * H, *pb = p1 + (int64_t)D * H;
    const int64_t parts = (int64_t)(PRE ? O : O + D + 1) * H;
    for (int n0 = 0; n0 < B; n0 += ROWS) {
        int rows = B - n0 < ROWS ? B - n0 : ROWS;
        memset(part, 0, sizeof(float) * parts);
        for (int64_t n = n0; n < n0 + rows; ++n) {
            v8f gs[MAX_O], xs[ROW_INPUTS];
            for (int o = 0; o < O; ++o) gs[o] = splat(g[n * O + o]);
            for (int d = 0; d < D; ++d) xs[d] = splat(x[n * D + d]);
            for (int j = 0; j < H; j += 8) {
                v8f zj;
                if (PRE) zj = load8(x + n * H + j);
                else {
                    zj = load8(b1 + j);
                    for (int d = 0; d < D; ++d) zj = fma8(xs[d], load8(W1 + (int64_t)d * H + j), zj);
                }
                v8f slope, h = activation(zj, lif, n, j, &slope, 0);
                v8f dh = splat(0.0f);
                for (int o = 0; o < O; ++o) {
                    dh = fma8(gs[o], load8(W2t + (int64_t)o * H + j), dh);
                    float *q = p2 + (int64_t)o * H + j;
                    store8(q, fma8(gs[o], h, load8(q)));
                }
                v8f dz = dh * slope;
                if (PRE) {
                    store8(dW1 + n * H + j, dz);
                    continue;
                }
                store8(pb + j, load8(pb + j) + dz);
                for (int d = 0; d < D; ++d) {
                    float *q = p1 + (int64_t)d * H + j;
                    store8(q, fma8(xs[d], dz, load8(q)));
                }
            }
        }
        for (int64_t i = 0; i < (int64_t)O * H; i += 8) store8(dW2t + i, load8(dW2t + i) + load8(p2 + i));
        if (PRE) continue;
        for (int64_t i = 0; i < (int64_t)D * H; i += 8) store8(dW1 + i, load8(dW1 + i) + load8(p1 + i));
        for (int64_t i = 0; i < H; i += 8) store8(db1 + i, load8(db1 + i) + load8(pb + i));
    }
}

/* One member's weight gradients from g = dL/dout [B, O], overwritten. With
   PRE (x the pre-activation z [B, H]), dW1 receives dL/dz [B, H] instead and
   db1 is unused. */
static inline __attribute__((always_inline)) void backward_member(
        const int PRE, int B, const int D, int H, const int O, const float *x, const float *W1, const float *b1,
        const float *W2t, const float *g, float *dW1, float *db1, float *dW2t, float *db2, const lif_t *lif,
        float *part) {
    v8f w1[MAX_D], w2[MAX_O], a1[MAX_D], a2[MAX_O];
    memset(dW2t, 0, sizeof(float) * O * H);
    if (!PRE) {
        memset(dW1, 0, sizeof(float) * D * H);
        memset(db1, 0, sizeof(float) * H);
    }
    for (int o = 0; o < O; ++o) {
        double s = 0.0; /* B terms of one column: a double sum keeps it within float rounding of the exact sum */
        for (int n = 0; n < B; ++n) s += g[(int64_t)n * O + o];
        db2[o] = (float)s;
    }
    if (ROW_PATH(PRE, D, lif)) {
        backward_rows(PRE, B, D, H, O, x, W1, b1, W2t, g, dW1, db1, dW2t, lif, part);
        return;
    }
    for (int n0 = 0; n0 < B; n0 += ROWS) {
        int rows = B - n0 < ROWS ? B - n0 : ROWS;
        for (int j = 0; j < H; j += 8) {
            for (int d = 0; d < D; ++d) { w1[d] = load8(W1 + (int64_t)d * H + j); a1[d] = splat(0.0f); }
            for (int o = 0; o < O; ++o) { w2[o] = load8(W2t + (int64_t)o * H + j); a2[o] = splat(0.0f); }
            v8f bj = load8(b1 + j), ab = splat(0.0f);
            for (int r0 = 0; r0 < rows; r0 += GROUP) {
                int m = rows - r0 < GROUP ? rows - r0 : GROUP;
                const float *xg = x + (n0 + r0) * (int64_t)D;
                v8f zs[GROUP], dzs[GROUP];
                hidden_group(xg, w1, bj, D, m, zs);
                for (int i = 0; i < m; ++i) {
                    int64_t n = n0 + r0 + i;
                    const float *gn = g + n * O;
                    v8f slope, h = activation(zs[i], lif, n, j, &slope, 0);
                    v8f dh = splat(0.0f);
                    for (int o = 0; o < O; ++o) {
                        dh = fma8(splat(gn[o]), w2[o], dh);
                        a2[o] = fma8(splat(gn[o]), h, a2[o]);
                    }
                    v8f dz = dh * slope;
                    ab = ab + dz;
                    dzs[i] = dz;
                }
                /* dW1's tile: each input's accumulator takes the group's rows in row order, as one row at a
                   time would, but is loaded and stored once per group. */
                for (int d = 0; d < D; ++d) {
                    v8f a = a1[d];
                    for (int i = 0; i < m; ++i) a = fma8(splat(xg[(int64_t)i * D + d]), dzs[i], a);
                    a1[d] = a;
                }
            }
            for (int d = 0; d < D; ++d) store8(dW1 + (int64_t)d * H + j, load8(dW1 + (int64_t)d * H + j) + a1[d]);
            for (int o = 0; o < O; ++o) store8(dW2t + (int64_t)o * H + j, load8(dW2t + (int64_t)o * H + j) + a2[o]);
            store8(db1 + j, load8(db1 + j) + ab);
        }
    }
}

/* Every member. The Cartpole shape (4 observations; one action's mean and
   the value) and, for PRE, the Cartpole and Ant heads (2 and 9 outputs) have
   their own unrolled copies, every other shape the general loops: the
   arithmetic, and so the bits, are the same in all. */
#define CARTPOLE(D, O) ((D) == 4 && (O) == 2)
#define DISPATCH(call, PRE, D, O)                                         \
    do {                                                                  \
        if (PRE && (O) == 2) call(1, 0, 2);                               \
        else if (PRE && (O) == 9) call(1, 0, 9);                          \
        else if (PRE) call(1, 0, O);                                      \
        else if (CARTPOLE(D, O)) call(0, 4, 2);                           \
        else call(0, D, O);                                               \
    } while (0)

/* Member k's view of the LIF operands (in *slot), or NULL for the ANN. */
static inline const lif_t *member_lif(const lif_t *lif, int k, lif_t *slot) {
    if (!lif) return 0;
    *slot = *lif;
    slot->v_prev += k * lif->v_member;
    return slot;
}

/* PRE: x is z [K, B, H] (D 0). */
static inline __attribute__((always_inline)) int forward_all(
        const int PRE, int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
        const float *W2t, const float *b2, float *out, const lif_t *lif) {
    if (D > MAX_D || O > MAX_O || H % 8 || (PRE && D)) return -1;
    v8f acc[ROWS * O]; /* each row's partial head sums, one vector per output */
    int64_t x_member = (int64_t)B * (PRE ? H : D);
    for (int k = 0; k < K; ++k) {
        const float *xk = x + k * x_member, *W1k = PRE ? 0 : W1 + (int64_t)k * D * H;
        const float *b1k = PRE ? 0 : b1 + (int64_t)k * H;
        const float *W2k = W2t + (int64_t)k * O * H, *b2k = b2 + (int64_t)k * O;
        float *outk = out + (int64_t)k * B * O, *v_new = 0;
        double *spikes = 0;
        lif_t slot;
        const lif_t *lk = member_lif(lif, k, &slot);
        if (lif) {
            v_new = lif->v_new ? lif->v_new + (int64_t)k * B * H : 0;
            spikes = lif->spikes ? lif->spikes + k : 0;
        }
#define FORWARD(P, DD, OO) forward_member(P, B, DD, H, OO, xk, W1k, b1k, W2k, b2k, outk, acc, lk, v_new, spikes)
        DISPATCH(FORWARD, PRE, D, O);
#undef FORWARD
    }
    return 0;
}

/* PRE: x is z [K, B, H] (D 0) and dW1 receives dL/dz [K, B, H]. */
static inline __attribute__((always_inline)) int backward_all(
        const int PRE, int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
        const float *W2t, const float *g, float *dW1, float *db1, float *dW2t, float *db2, const lif_t *lif) {
    if (D > MAX_D || O > MAX_O || H % 8 || (PRE && D)) return -1;
    int64_t x_member = (int64_t)B * (PRE ? H : D), dw1_member = PRE ? (int64_t)B * H : (int64_t)D * H;
    float *part = 0; /* backward_rows' partial sums */
    size_t part_rows = !ROW_PATH(PRE, D, lif) ? 0 : PRE ? (size_t)O : (size_t)(O + D + 1);
    if (part_rows && !(part = aligned_alloc(32, sizeof(float) * part_rows * H))) return -2;
    for (int k = 0; k < K; ++k) {
        const float *xk = x + k * x_member, *gk = g + (int64_t)k * B * O;
        const float *W1k = PRE ? 0 : W1 + (int64_t)k * D * H, *W2k = W2t + (int64_t)k * O * H;
        const float *b1k = PRE ? 0 : b1 + (int64_t)k * H;
        float *dW1k = dW1 + k * dw1_member, *dW2k = dW2t + (int64_t)k * O * H;
        float *db1k = PRE ? 0 : db1 + (int64_t)k * H, *db2k = db2 + (int64_t)k * O;
        lif_t slot;
        const lif_t *lk = member_lif(lif, k, &slot);
#define BACKWARD(P, DD, OO) backward_member(P, B, DD, H, OO, xk, W1k, b1k, W2k, gk, dW1k, db1k, dW2k, db2k, lk, part)
        DISPATCH(BACKWARD, PRE, D, O);
#undef BACKWARD
    }
    free(part);
    return 0;
}

/* ---- The exported entry points (runners/fused_layer.py). */

/* The ANN: out [K, B, O] = b2 + elu(b1 + x W1) W2. */
int fused_layer_forward(int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
                        const float *W2t, const float *b2, float *out) {
    return forward_all(0, K, B, D, H, O, x, W1, b1, W2t, b2, out, 0);
}

/* Given g = dL/dout [K, B, O], writes dL/dW1 [K, D, H], dL/db1 [K, H],
   dL/dW2t [K, O, H] and dL/db2 [K, O] (overwritten, not accumulated). */
int fused_layer_backward(int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
                         const float *W2t, const float *g, float *dW1, float *db1, float *dW2t, float *db2) {
    return backward_all(0, K, B, D, H, O, x, W1, b1, W2t, g, dW1, db1, dW2t, db2, 0);
}

/* The SNN: out [K, B, O] = b2 + s W2 for the spikes s of one LIF tick (lif_t). */
int fused_snn_forward(int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
                      const float *W2t, const float *b2, const float *v_prev, int64_t v_member, int64_t v_row,
                      float decay, float threshold, int hard, float *out, float *v_new, double *spikes) {
    lif_t lif = {v_prev, v_member, v_row, decay, threshold, 0.0f, hard, RECTANGULAR, v_new, spikes};
    return forward_all(0, K, B, D, H, O, x, W1, b1, W2t, b2, out, &lif);
}

int fused_snn_backward(int K, int B, int D, int H, int O, const float *x, const float *W1, const float *b1,
                       const float *W2t, const float *v_prev, int64_t v_member, int64_t v_row, float decay,
                       float threshold, int hard, int kind, float width, const float *g,
                       float *dW1, float *db1, float *dW2t, float *db2) {
    if (kind != RECTANGULAR && kind != POLYNOMIAL) return -1;
    lif_t lif = {v_prev, v_member, v_row, decay, threshold, width, hard, kind, 0, 0};
    return backward_all(0, K, B, D, H, O, x, W1, b1, W2t, g, dW1, db1, dW2t, db2, &lif);
}

/* The heads of a net whose last hidden pre-activation z [K, B, H] is given:
   out [K, B, O] = b2 + elu(z) W2. */
int fused_heads_forward(int K, int B, int H, int O, const float *z, const float *W2t, const float *b2, float *out) {
    return forward_all(1, K, B, 0, H, O, z, 0, 0, W2t, b2, out, 0);
}

/* Given g = dL/dout [K, B, O], writes dL/dz [K, B, H], dL/dW2t [K, O, H] and dL/db2 [K, O]. */
int fused_heads_backward(int K, int B, int H, int O, const float *z, const float *W2t, const float *g,
                         float *dz, float *dW2t, float *db2) {
    return backward_all(1, K, B, 0, H, O, z, 0, 0, W2t, g, dz, 0, dW2t, db2, 0);
}

/* The SNN's: out [K, B, O] = b2 + s W2 for the spikes s of one LIF tick of z (lif_t). */
int fused_snn_heads_forward(int K, int B, int H, int O, const float *z, const float *W2t, const float *b2,
                            const float *v_prev, int64_t v_member, int64_t v_row, float decay, float threshold,
                            int hard, float *out, float *v_new, double *spikes) {
    lif_t lif = {v_prev, v_member, v_row, decay, threshold, 0.0f, hard, RECTANGULAR, v_new, spikes};
    return forward_all(1, K, B, 0, H, O, z, 0, 0, W2t, b2, out, &lif);
}

int fused_snn_heads_backward(int K, int B, int H, int O, const float *z, const float *W2t, const float *v_prev,
                             int64_t v_member, int64_t v_row, float decay, float threshold, int hard, int kind,
                             float width, const float *g, float *dz, float *dW2t, float *db2) {
    if (kind != RECTANGULAR && kind != POLYNOMIAL) return -1;
    lif_t lif = {v_prev, v_member, v_row, decay, threshold, width, hard, kind, 0, 0};
    return backward_all(1, K, B, 0, H, O, z, 0, 0, W2t, g, dz, 0, dW2t, db2, &lif);
}

/* ELU (alpha 1) of the hidden layers before the last, in place: x [n] <- elu(x),
   by the same elu_tile as the heads (so the same bits as the last layer's
   activation). The n % 8 tail goes through a zero-padded vector: each lane's
   arithmetic is its own, so a tail element rounds as it would in a full one. */
void fused_elu_forward(int64_t n, float *x) {
    int64_t i = 0;
    for (; i + 8 <= n; i += 8) store8(x + i, elu_tile(load8(x + i), 0));
    if (i < n) {
        float t[8] = {0};
        memcpy(t, x + i, sizeof(float) * (n - i));
        store8(t, elu_tile(load8(t), 0));
        memcpy(x + i, t, sizeof(float) * (n - i));
    }
}

/* The gradient from the output y = elu(x): dx = g * (y + 1) where y <= 0, else g: ATen's
   elu_backward from the result (alpha 1), the same operations and so the same bits. */
static inline v8f elu_grad8(v8f y, v8f g) { return select8(y <= splat(0.0f), g * (y + splat(1.0f)), g); }

void fused_elu_backward(int64_t n, const float *y, const float *g, float *dx) {
    int64_t i = 0;
    for (; i + 8 <= n; i += 8) store8(dx + i, elu_grad8(load8(y + i), load8(g + i)));
    if (i < n) {
        float ty[8] = {0}, tg[8] = {0};
        memcpy(ty, y + i, sizeof(float) * (n - i));
        memcpy(tg, g + i, sizeof(float) * (n - i));
        store8(ty, elu_grad8(load8(ty), load8(tg)));
        memcpy(dx + i, ty, sizeof(float) * (n - i));
    }
}
