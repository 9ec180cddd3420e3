/* The vector half of _transfer.c, included once per vector width: before each
   #include, _transfer.c defines LANES (floats per vector). Every name below gets the
   width as a suffix (load → load_8, rows_of → rows_of_16), so that one file holds an
   8-lane copy (plain SSE2 and AVX2 + FMA) and a 16-lane one (AVX-512), all from this
   one text. A pixel is one lane and its arithmetic is the same in every copy. */

#define WIDE_(name, lanes) name##_##lanes
#define WIDE(name, lanes) WIDE_(name, lanes)
#define vfloat WIDE(vfloat, LANES)
#define vint WIDE(vint, LANES)
#define load WIDE(load, LANES)
#define splat WIDE(splat, LANES)
#define exp_negative WIDE(exp_negative, LANES)
#define add_sums WIDE(add_sums, LANES)
#define row_pair WIDE(row_pair, LANES)
#define block_sums WIDE(block_sums, LANES)
#define finish_pixels WIDE(finish_pixels, LANES)
#define rows_of WIDE(rows_of, LANES)

typedef float vfloat __attribute__((vector_size(LANES * sizeof(float))));
typedef int32_t vint __attribute__((vector_size(LANES * sizeof(int32_t))));

static inline __attribute__((always_inline)) vfloat load(const float *p) {
    vfloat v;
    memcpy(&v, p, sizeof v);  /* an unaligned vector load */
    return v;
}

static inline __attribute__((always_inline)) vfloat splat(float x) { return (vfloat){0} + x; }

/* exp(−z) for z ≥ 0, as z·log2(e) = n + f: 2⁻ⁿ from the exponent bits, e^(−f·ln2) from
   a Taylor polynomial to f⁶ (|f·ln2| ≤ ln2/2: relative error < 2e-7). z is clamped at
   87 (e⁻⁸⁷ ≈ 1.6e-38, float32's smallest normal). libm's expf does not vectorize. */
static inline __attribute__((always_inline)) vfloat exp_negative(vfloat z) {
    const vfloat top = splat(87.0f);
    const vint below = z < top;
    const vfloat t = (vfloat)(((vint)z & below) | ((vint)top & ~below)) * 1.44269504088896341f;
    const vint n = __builtin_convertvector(t + 0.5f, vint);
    const vfloat f = (t - __builtin_convertvector(n, vfloat)) * -0.693147180559945309f;
    /* Estrin's scheme: the same polynomial as Horner's, in a chain half as long. */
    const vfloat f2 = f * f;
    const vfloat low = (f + 1.0f) + f2 * (f * (1.0f / 6.0f) + 0.5f);
    const vfloat high = (f * (1.0f / 120.0f) + (1.0f / 24.0f)) + f2 * (1.0f / 720.0f);
    return (low + (f2 * f2) * high) * (vfloat)((127 - n) << 23);
}

static inline __attribute__((always_inline)) void add_sums(float *acc, Py_ssize_t acc_plane,
                                                             const vfloat *sum,
                                                             const int values_count) {
    for (int v = 0; v < values_count; v++) {
        vfloat a = load(acc + v * acc_plane) + sum[v];
        memcpy(acc + v * acc_plane, &a, sizeof a);
    }
}

/* The pairs of plane rows j and jj = j + ty (ty ≥ 0): pixel x of row j with pixel x + dx of
   row jj, for dx = −r … r (dx ≥ 1 where ty = 0: each pair of a row once). Each pair's
   weight is computed once, kept in ``weights`` (one row per dx), and added to both
   pixels' sums where they are this block's (p_own, q_own). Three loops, not one: the
   weights from the 9 guide planes, then row j's sums over dx, then row jj's, so that no
   loop needs more plane pointers than the CPU has registers (one fused loop kept its 17
   plane offsets on the stack: ≈ 1.08× the time, the same sums bit for bit). */
static inline __attribute__((always_inline)) void row_pair(
    const Band *b, int j, int ty, float *acc_j, float *acc_jj, Py_ssize_t acc_plane,
    float *weights, int weights_stride, int padded, const int values_count, const int p_own,
    const int q_own) {
    const float *guides = b->guides, *values = b->values;
    const Py_ssize_t stride = b->stride, plane = b->plane;
    const int radius = b->radius, side = 2 * radius + 1, jj = j + ty;
    const int dx_first = ty == 0 ? 1 : -radius;
    const float *spatial = b->spatial + (ty + radius) * side + radius;
    const float *p_guides = guides + j * stride + radius, *q_guides = guides + jj * stride + radius;
    const float *p_values = values + j * stride + radius, *q_values = values + jj * stride + radius;
    float *kept = weights + radius * weights_stride + radius;  /* row dx: kept + dx·stride */
    for (int x = 0; x < padded; x += LANES) {
        vfloat guide[GUIDES];
        for (int c = 0; c < GUIDES; c++) guide[c] = load(p_guides + c * plane + x);
        for (int dx = dx_first; dx <= radius; dx++) {
            /* Three partial sums: one chain of nine multiply-adds would bound the loop by
               its latency, not by its arithmetic. */
            vfloat z[3] = {splat(spatial[dx]), splat(0.0f), splat(0.0f)};
            for (int c = 0; c < GUIDES; c++) {
                const vfloat d = load(q_guides + c * plane + x + dx) - guide[c];
                z[c % 3] += d * d;
            }
            const vfloat w = exp_negative(z[0] + (z[1] + z[2]));
            memcpy(kept + dx * weights_stride + x, &w, sizeof w);
        }
    }
    if (p_own) /* Pixel x of row j from pixels x + dx of row jj. */
        for (int x = 0; x < padded; x += LANES) {
            vfloat sum[DEMODULATED_VALUES];
            for (int v = 0; v < values_count; v++) sum[v] = splat(0.0f);
            for (int dx = dx_first; dx <= radius; dx++) {
                const vfloat w = load(kept + dx * weights_stride + x);
                for (int v = 0; v < values_count; v++)
                    sum[v] += w * load(q_values + v * plane + x + dx);
            }
            add_sums(acc_j + x, acc_plane, sum, values_count);
        }
    if (q_own) /* Pixel x of row jj from pixels x − dx of row j (kept weights beyond the row are 0). */
        for (int x = 0; x < padded; x += LANES) {
            vfloat sum[DEMODULATED_VALUES];
            for (int v = 0; v < values_count; v++) sum[v] = splat(0.0f);
            for (int dx = dx_first; dx <= radius; dx++) {
                const vfloat w = load(kept + dx * weights_stride + x - dx);
                for (int v = 0; v < values_count; v++)
                    sum[v] += w * load(p_values + v * plane + x - dx);
            }
            add_sums(acc_jj + x, acc_plane, sum, values_count);
        }
}

/* The window sums of output rows first … last−1 (plane rows first + r …) into ``acc``
   (values_count planes of (last − first) × padded floats, zeroed). The block walks plane
   rows from r above its own, pairing each with itself and the r rows below; a pixel thus
   gets its sums in one fixed order (rows above first, farthest first; then its own tap
   and row; then the rows below), whatever the blocks. */
static inline __attribute__((always_inline)) void block_sums(const Band *b, int first, int last,
                                                               float *acc, float *weights,
                                                               int padded,
                                                               const int values_count) {
    const int radius = b->radius, own_first = first + radius, own_last = last + radius;
    const int weights_stride = padded + 2 * radius;
    const Py_ssize_t acc_plane = (Py_ssize_t)(last - first) * padded;
    for (int j = first; j < own_last; j++) {
        const int p_own = j >= own_first;
        float *acc_j = acc + (Py_ssize_t)(j - own_first) * padded;  /* used where p_own */
        if (p_own) {  /* the pixel's own tap, of weight exp(−0) = 1 */
            const float *own = b->values + j * b->stride + b->radius;
            for (int v = 0; v < values_count; v++)
                for (int x = 0; x < padded; x++) acc_j[v * acc_plane + x] += own[v * b->plane + x];
        }
        for (int ty = 0; ty <= radius; ty++) {
            const int jj = j + ty, q_own = jj >= own_first && jj < own_last;
            float *acc_jj = acc + (Py_ssize_t)(jj - own_first) * padded;
            if (p_own && q_own)
                row_pair(b, j, ty, acc_j, acc_jj, acc_plane, weights, weights_stride, padded,
                         values_count, 1, 1);
            else if (p_own)
                row_pair(b, j, ty, acc_j, acc_jj, acc_plane, weights, weights_stride, padded,
                         values_count, 1, 0);
            else if (q_own)
                row_pair(b, j, ty, acc_j, acc_jj, acc_plane, weights, weights_stride, padded,
                         values_count, 0, 1);
        }
    }
}

/* finish() for LANES pixels at once, p … p + LANES − 1 of one row (their sums at
   ``sums``, their albedo at ``own_albedo``): the same operations in the same order, so the
   same bits (a lane's arithmetic is a scalar's); one by one, its five divisions a pixel
   had taken ≈ 13 % of the kernel's time. */
static inline __attribute__((always_inline)) void finish_pixels(const Band *b, const float *sums,
                                                                  Py_ssize_t acc_plane,
                                                                  const float *own_albedo,
                                                                  Py_ssize_t p) {
    vfloat s[DEMODULATED_VALUES], rgb[3];
    for (int v = 0; v < b->values_count; v++) s[v] = load(sums + v * acc_plane);
    const vfloat luma = load(b->guide_luma + p);
    const vint lit = s[3] > splat(b->min_net_luma) * s[4];
    const vfloat q = luma / s[3];
    for (int c = 0; c < 3; c++) rgb[c] = s[c] * q;
    if (b->values_count == DEMODULATED_VALUES) {
        vfloat m[3], norm = splat(0.0f);
        for (int c = 0; c < 3; c++) {
            m[c] = load(own_albedo + c * b->plane) * s[c] / s[PLAIN_VALUES + c];
            norm += splat(b->luma_weights[c]) * m[c];
        }
        const vint lit_albedo = (load(b->albedo_luma + p) > splat(b->min_albedo)) & (norm > 0.0f);
        const vfloat scale = luma / norm;
        for (int c = 0; c < 3; c++) {
            const vint m_c = (vint)(m[c] * scale);
            rgb[c] = (vfloat)((m_c & lit_albedo) | ((vint)rgb[c] & ~lit_albedo));
        }
    }
    float lanes[3][LANES];
    int32_t lit_lanes[LANES];
    memcpy(lanes, rgb, sizeof lanes);
    memcpy(lit_lanes, &lit, sizeof lit_lanes);
    float *out = b->out + 3 * p;
    const float *oidn = b->oidn + 3 * p;
    for (int i = 0; i < LANES; i++)
        for (int c = 0; c < 3; c++) out[3 * i + c] = lit_lanes[i] ? lanes[c][i] : oidn[3 * i + c];
}

/* Output rows first … last−1 from their sums; ``acc`` and ``weights`` are zeroed scratch.
   The sums' loops come in two copies with the value count fixed, so that they unroll. */
static inline __attribute__((always_inline)) void rows_of(const Band *b, int first, int last,
                                                            float *acc, float *weights,
                                                            int padded) {
    const int demodulated = b->values_count == DEMODULATED_VALUES;
    if (demodulated)
        block_sums(b, first, last, acc, weights, padded, DEMODULATED_VALUES);
    else
        block_sums(b, first, last, acc, weights, padded, PLAIN_VALUES);
    const Py_ssize_t acc_plane = (Py_ssize_t)(last - first) * padded;
    for (int k = first; k < last; k++) {
        const float *sums = acc + (Py_ssize_t)(k - first) * padded;
        const float *own_albedo = b->values + PLAIN_VALUES * b->plane +
                                  (k + b->radius) * b->stride + b->radius;
        int x = 0;
        for (; x + LANES <= b->width; x += LANES)
            finish_pixels(b, sums + x, acc_plane, own_albedo + x, (Py_ssize_t)k * b->width + x);
        for (; x < b->width; x++) {
            float pixel[DEMODULATED_VALUES], albedo[3] = {0.0f, 0.0f, 0.0f};
            for (int v = 0; v < b->values_count; v++) pixel[v] = sums[v * acc_plane + x];
            for (int c = 0; c < 3 && demodulated; c++) albedo[c] = own_albedo[c * b->plane + x];
            finish(b, pixel, albedo, (Py_ssize_t)k * b->width + x);
        }
    }
}

#undef vfloat
#undef vint
#undef load
#undef splat
#undef exp_negative
#undef add_sums
#undef row_pair
#undef block_sums
#undef finish_pixels
#undef rows_of
