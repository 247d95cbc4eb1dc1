/* The controller GRU's recurrence and its backward pass (langpolicy.policy.gru).
 *
 * PyTorch's GRU, one layer, float32, row-major:
 *   gh  = W_hh h_{t-1} + b_hh                     (3H: r, z, n parts)
 *   r   = sigmoid(gi_r + gh_r), z = sigmoid(gi_z + gh_z)
 *   n   = tanh(gi_n + r * gh_n)
 *   h_t = n + z * (h_{t-1} - n)
 * gi = W_ih x_t + b_ih (and its gradient) is PyTorch's, for all steps at once; this file
 * holds the sequential part: the forward loop, and the backward loop with dL/dgi, dL/dh0,
 * dL/dW_hh and dL/db_hh. Compiled on first use by langpolicy.policy.gru_native; no Python
 * API, no threads (deterministic).
 */
#include <stdlib.h>
#include <string.h>

/* exp(x) for the gates: 2^i * p(f) with x log2(e) = i + f, f in [-0.5, 0.5], p a degree-6
 * polynomial (relative error ~2e-7, float rounding); inline, so the loops vectorise. */
static inline float exp_(float x) {
    x = x < -87.0f ? -87.0f : (x > 88.0f ? 88.0f : x);
    const float y = x * 1.44269504089f;
    const float i = __builtin_roundf(y);
    const float f = (y - i) * 0.69314718056f; /* exp(f), |f| <= ln2 / 2 */
    float p = 1.0f / 720.0f;
    p = p * f + 1.0f / 120.0f;
    p = p * f + 1.0f / 24.0f;
    p = p * f + 1.0f / 6.0f;
    p = p * f + 0.5f;
    p = p * f + 1.0f;
    p = p * f + 1.0f;
    union { float f; int i; } u = {.i = ((int)i + 127) << 23};
    return p * u.f;
}
static inline float sigm(float x) { return 1.0f / (1.0f + exp_(-x)); }
/* tanh through the same exp */
static inline float tanh_(float x) { return 2.0f * sigm(2.0f * x) - 1.0f; }

/* A block of R rows of gh = b_hh + h_prev W_hh^T, all 3H = 16 NV columns held in vector
 * registers while k runs over the hidden units (a GEMM micro-kernel; NV and R constant at
 * each call site, so the loops unroll). */
typedef float v16 __attribute__((vector_size(64)));

static inline __attribute__((always_inline)) void gh_block(
    int NV, int R, int H, const float *const *hp, const float *wt, const float *bh, float *gh) {
    v16 acc[4][12];
    for (int i = 0; i < R; i++)
        for (int v = 0; v < NV; v++) memcpy(&acc[i][v], bh + 16 * v, 64);
    for (int k = 0; k < H; k++) {
        v16 wv[12];
#pragma GCC unroll 12
        for (int v = 0; v < NV; v++) memcpy(&wv[v], wt + (size_t)k * 16 * NV + 16 * v, 64);
#pragma GCC unroll 4
        for (int i = 0; i < R; i++) {
            const float hk = hp[i][k];
#pragma GCC unroll 12
            for (int v = 0; v < NV; v++) acc[i][v] += hk * wv[v];
        }
    }
    for (int i = 0; i < R; i++)
        for (int v = 0; v < NV; v++) memcpy(gh + (size_t)i * 16 * NV + 16 * v, &acc[i][v], 64);
}

/* gh rows for rows b0 .. b0 + R - 1; any 3H, vectorised where 3H = 16 NV, NV <= 12. */
static void gh_rows(int R, int H, const float *const *hp, const float *wt, const float *bh,
                    float *gh) {
    const int G = 3 * H;
#define GH_CASE(nv)                                                       \
    case nv:                                                              \
        if (R == 2) gh_block(nv, 2, H, hp, wt, bh, gh);                   \
        else for (int i = 0; i < R; i++) gh_block(nv, 1, H, hp + i, wt, bh, gh + i * G); \
        return;
    if (G % 16 == 0) {
        switch (G / 16) {
            GH_CASE(1) GH_CASE(2) GH_CASE(3) GH_CASE(4) GH_CASE(5) GH_CASE(6)
            GH_CASE(7) GH_CASE(8) GH_CASE(9) GH_CASE(10) GH_CASE(11) GH_CASE(12)
        }
    }
#undef GH_CASE
    for (int i = 0; i < R; i++) {
        float *restrict a = gh + (size_t)i * G;
        memcpy(a, bh, sizeof(float) * G);
        for (int k = 0; k < H; k++) {
            const float hk = hp[i][k];
            const float *restrict wk = wt + (size_t)k * G;
            for (int j = 0; j < G; j++) a[j] += hk * wk[j];
        }
    }
}

/* gi (T,B,3H), h0 (B,H), w (3H,H), bh (3H) -> out, n, ghn (T,B,H), rz (T,B,2H).
 * Returns 0, or -1 if memory ran out. */
int gru_forward(int T, int B, int H, const float *gi, const float *h0, const float *w,
                const float *bh, float *out, float *rz, float *n, float *ghn) {
    const int G = 3 * H;
    float *wt = malloc(sizeof(float) * (size_t)G * H); /* (H, 3H): rows of W_hh^T */
    float *acc = malloc(sizeof(float) * (size_t)G * 2); /* gh of 2 rows */
    if (!wt || !acc) { free(wt); free(acc); return -1; }
    for (int j = 0; j < G; j++)
        for (int k = 0; k < H; k++) wt[k * G + j] = w[j * H + k];
    for (int t = 0; t < T; t++) {
        for (int b0 = 0; b0 < B; b0 += 2) {
            const int R = B - b0 < 2 ? B - b0 : 2;
            const float *hp[2];
            for (int i = 0; i < R; i++)
                hp[i] = t ? out + ((size_t)(t - 1) * B + b0 + i) * H : h0 + (size_t)(b0 + i) * H;
            gh_rows(R, H, hp, wt, bh, acc);
            for (int i = 0; i < R; i++) {
                const size_t row = (size_t)t * B + b0 + i;
                const float *restrict g = gi + row * G;
                const float *restrict gh = acc + i * G;
                const float *restrict hpi = hp[i];
                float *restrict o = out + row * H;
                float *restrict rzb = rz + row * 2 * H;
                float *restrict nb = n + row * H;
                float *restrict gn = ghn + row * H;
                for (int j = 0; j < 2 * H; j++) rzb[j] = sigm(g[j] + gh[j]);
                /* three simple loops: each one vectorises */
                for (int k = 0; k < H; k++) gn[k] = gh[2 * H + k];
                for (int k = 0; k < H; k++) nb[k] = tanh_(g[2 * H + k] + rzb[k] * gn[k]);
                for (int k = 0; k < H; k++) o[k] = nb[k] + rzb[H + k] * (hpi[k] - nb[k]);
            }
        }
    }
    free(wt);
    free(acc);
    return 0;
}

/* dh_prev (H) = base (H) + dgh (3H) W_hh (3H,H) for one row, the H = 16 NV outputs held in
 * vector registers while j runs over the 3H gate gradients. */
static inline __attribute__((always_inline)) void dh_row(
    int NV, int H, const float *dgh, const float *w, const float *base, float *dh) {
    v16 acc[8];
#pragma GCC unroll 8
    for (int v = 0; v < NV; v++) memcpy(&acc[v], base + 16 * v, 64);
    for (int j = 0; j < 3 * H; j++) {
        const float gj = dgh[j];
#pragma GCC unroll 8
        for (int v = 0; v < NV; v++) {
            v16 wv;
            memcpy(&wv, w + (size_t)j * H + 16 * v, 64);
            acc[v] += gj * wv;
        }
    }
#pragma GCC unroll 8
    for (int v = 0; v < NV; v++) memcpy(dh + 16 * v, &acc[v], 64);
}

static void dh_prev_row(int H, const float *dgh, const float *w, const float *base, float *dh) {
#define DH_CASE(nv) \
    case nv: dh_row(nv, H, dgh, w, base, dh); return;
    if (H % 16 == 0) {
        switch (H / 16) { DH_CASE(1) DH_CASE(2) DH_CASE(3) DH_CASE(4) DH_CASE(5) DH_CASE(6)
                          DH_CASE(7) DH_CASE(8) }
    }
#undef DH_CASE
    memcpy(dh, base, sizeof(float) * H);
    for (int j = 0; j < 3 * H; j++) {
        const float gj = dgh[j];
        const float *restrict wj = w + (size_t)j * H;
        for (int k = 0; k < H; k++) dh[k] += gj * wj[k];
    }
}

/* dw (3H,H) += dgh (3H) outer h_prev (H): one row's share of dL/dW_hh. */
static void dw_row(int H, const float *dgh, const float *hp, float *dw) {
    for (int j = 0; j < 3 * H; j++) {
        const float gj = dgh[j];
        float *restrict wj = dw + (size_t)j * H;
        const float *restrict h = hp;
        for (int k = 0; k < H; k++) wj[k] += gj * h[k];
    }
}

/* d_out (T,B,H) and the saved forward tensors -> d_gi (T,B,3H); dh (B,H), dw (3H,H) and
 * db (3H) enter as zeros and leave as dL/dh0, dL/dW_hh and dL/db_hh. Returns 0, or -1 if
 * memory ran out. */
int gru_backward(int T, int B, int H, const float *d_out, const float *h0, const float *w,
                 const float *out, const float *rz, const float *n, const float *ghn,
                 float *d_gi, float *dh, float *dw, float *db) {
    const int G = 3 * H;
    float *tmp = malloc(sizeof(float) * (size_t)H * 6);
    if (!tmp) return -1;
    float *restrict d = tmp, *restrict dpn = tmp + H, *restrict base = tmp + 2 * H;
    float *restrict dgh = tmp + 3 * H; /* (3H) this row's dL/dgh */
    for (int t = T - 1; t >= 0; t--) {
        for (int b = 0; b < B; b++) {
            const size_t row = (size_t)t * B + b;
            const float *restrict hp =
                t ? out + ((size_t)(t - 1) * B + b) * H : h0 + (size_t)b * H;
            const float *restrict r = rz + row * 2 * H;
            const float *restrict z = r + H;
            const float *restrict nb = n + row * H;
            const float *restrict gn = ghn + row * H;
            const float *restrict dout = d_out + row * H;
            float *restrict dgi = d_gi + row * G;
            float *restrict dhb = dh + (size_t)b * H;
            /* simple loops, each one vectorises */
            for (int k = 0; k < H; k++) d[k] = dhb[k] + dout[k];
            for (int k = 0; k < H; k++) dpn[k] = d[k] * (1.0f - z[k]) * (1.0f - nb[k] * nb[k]);
            for (int k = 0; k < H; k++) dgi[k] = dpn[k] * gn[k] * r[k] * (1.0f - r[k]);
            for (int k = 0; k < H; k++)
                dgi[H + k] = d[k] * (hp[k] - nb[k]) * z[k] * (1.0f - z[k]);
            for (int k = 0; k < H; k++) dgi[2 * H + k] = dpn[k];
            for (int k = 0; k < 2 * H; k++) dgh[k] = dgi[k];
            for (int k = 0; k < H; k++) dgh[2 * H + k] = dpn[k] * r[k];
            for (int k = 0; k < H; k++) base[k] = d[k] * z[k];
            for (int j = 0; j < G; j++) db[j] += dgh[j];
            dw_row(H, dgh, hp, dw);
            dh_prev_row(H, dgh, w, base, dhb);
        }
    }
    free(tmp);
    return 0;
}
