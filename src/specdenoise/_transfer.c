/* The chroma transfer's window sums, compiled ahead of time (specdenoise.chroma_transfer).

   rows() computes, for each output pixel p, sums over the 225 taps q of its (2r+1)²
   window of w·value, w = exp(−spatial(q−p) − Σ_c (guide_c(q) − guide_c(p))²) over 9 guide
   planes (3 log colors, 6 aux, pre-scaled by Python), for each value plane (r, g, b, Y,
   |Y|, and with demodulation the 3 albedo planes), then turns the sums into the pixel's
   output (finish()). The weight is symmetric in p and q, so each pair of pixels is
   weighed once and added to both (row_pair()); eight pixels of a row are one vector, and
   a row's sums over the 15 column offsets stay in registers.

   Planes come channel-first and zero-padded by r on every side (pad()), so a tap beyond
   the image adds w·0: it counts nothing, like a tap that does not exist. Every pixel gets
   its sums in one fixed order (block_sums()), so its bits do not depend on how rows are
   split into bands or threads. Both functions release the GIL: Python threads run them
   on separate blocks of rows at once. */

#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>

#define LANES 8
#define GUIDES 9
#define PLAIN_VALUES 5        /* r, g, b, Y, |Y| */
#define DEMODULATED_VALUES 8  /* and the demodulation albedo's r, g, b */

typedef float vfloat __attribute__((vector_size(LANES * sizeof(float))));
typedef int32_t vint __attribute__((vector_size(LANES * sizeof(int32_t))));

/* AVX2 + FMA where the CPU has them (chosen per call, rows()), plain SSE2 otherwise. */
#if defined(__x86_64__) && defined(__GNUC__)
#define HAVE_AVX2_PATH 1
#endif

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

typedef struct {
    const float *guides, *values, *spatial;  /* planes (channel, row, column); taps */
    const float *oidn, *guide_luma, *albedo_luma;  /* of the output rows */
    float *out;
    Py_ssize_t stride, plane;  /* floats per plane row, per plane */
    int radius, width, values_count;
    float luma_weights[3], min_net_luma, min_albedo;
} Band;

/* One output pixel from its window's sums: OIDN's luminance with the window's
   chromaticity, Σw·rgb · Y_oidn / Σw·Y; with demodulation (and an albedo), the light on
   the window's surfaces on the pixel's own albedo, m_c = a_c·Σw·rgb_c / Σw·a_c, scaled to
   Y_oidn. Where the window holds no light, or so much negative light that the ratio is
   unreliable, OIDN's color. Σw·a_c ≥ a_c > 0 (the pixel's own tap, the floor). */
static inline __attribute__((always_inline)) void finish(const Band *b, const float *sums,
                                                           const float *own_albedo, Py_ssize_t p) {
    float *out = b->out + 3 * p;
    const float luma = b->guide_luma[p];
    if (!(sums[3] > b->min_net_luma * sums[4])) {
        memcpy(out, b->oidn + 3 * p, 3 * sizeof(float));
        return;
    }
    const float q = luma / sums[3];
    for (int c = 0; c < 3; c++) out[c] = sums[c] * q;
    if (b->values_count == DEMODULATED_VALUES && b->albedo_luma[p] > b->min_albedo) {
        float m[3], norm = 0.0f;
        for (int c = 0; c < 3; c++) {
            m[c] = own_albedo[c] * sums[c] / sums[PLAIN_VALUES + c];
            norm += b->luma_weights[c] * m[c];
        }
        if (norm > 0.0f)
            for (int c = 0; c < 3; c++) out[c] = m[c] * (luma / norm);
    }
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
   weight is computed once and added to both pixels' sums where they are this block's
   (p_own, q_own): first row j's sums over all dx in registers (and the weights kept in
   ``weights``, one row per dx), then row jj's, from the kept weights. */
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
        vfloat guide[GUIDES], sum[DEMODULATED_VALUES];
        for (int c = 0; c < GUIDES; c++) guide[c] = load(p_guides + c * plane + x);
        for (int v = 0; v < values_count; v++) sum[v] = splat(0.0f);
        for (int dx = dx_first; dx <= radius; dx++) {
            /* Three partial sums: one chain of nine multiply-adds would bound the loop by
               its latency, not by its arithmetic. */
            vfloat z[3] = {splat(spatial[dx]), splat(0.0f), splat(0.0f)};
            for (int c = 0; c < GUIDES; c++) {
                const vfloat d = load(q_guides + c * plane + x + dx) - guide[c];
                z[c % 3] += d * d;
            }
            const vfloat w = exp_negative(z[0] + (z[1] + z[2]));
            if (p_own)
                for (int v = 0; v < values_count; v++)
                    sum[v] += w * load(q_values + v * plane + x + dx);
            if (q_own) memcpy(kept + dx * weights_stride + x, &w, sizeof w);
        }
        if (p_own) add_sums(acc_j + x, acc_plane, sum, values_count);
    }
    if (!q_own) return;
    /* Pixel x of row jj from pixels x − dx of row j (kept weights beyond the row are 0). */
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
        for (int x = 0; x < b->width; x++) {
            float pixel[DEMODULATED_VALUES], albedo[3] = {0.0f, 0.0f, 0.0f};
            for (int v = 0; v < b->values_count; v++) pixel[v] = sums[v * acc_plane + x];
            for (int c = 0; c < 3 && demodulated; c++) albedo[c] = own_albedo[c * b->plane + x];
            finish(b, pixel, albedo, (Py_ssize_t)k * b->width + x);
        }
    }
}

static void transfer_rows(const Band *b, int first, int last, float *acc, float *weights,
                          int padded) {
    rows_of(b, first, last, acc, weights, padded);
}

#ifdef HAVE_AVX2_PATH
__attribute__((target("avx2,fma"))) static void transfer_rows_avx2(const Band *b, int first,
                                                                   int last, float *acc,
                                                                   float *weights, int padded) {
    rows_of(b, first, last, acc, weights, padded);
}
#endif

/* Zeroed scratch of ``floats`` floats, on transparent huge pages where it spans one. A
   1080p band's sums are ≈ 35 MB: on 4 KiB pages that is 9,000 page faults per thread per
   call, and page faults taken by two threads at once cost ≈ 10× one thread's (the
   kernel's TLB shootdowns), which made a frame's first band 2.5× slower than the next. */
#define HUGE_PAGE ((size_t)2 << 20)
static float *zeroed_scratch(size_t floats) {
    const size_t bytes = floats * sizeof(float);
    void *p = NULL;
    if (bytes < HUGE_PAGE) return calloc(floats ? floats : 1, sizeof(float));
    const size_t rounded = (bytes + HUGE_PAGE - 1) / HUGE_PAGE * HUGE_PAGE;
    if (posix_memalign(&p, HUGE_PAGE, rounded) != 0) return NULL;
#ifdef MADV_HUGEPAGE
    madvise(p, rounded, MADV_HUGEPAGE);  /* advice only: without it, 4 KiB pages */
#endif
    memset(p, 0, bytes);
    return p;
}

static int has_floats(const Py_buffer *buffer, Py_ssize_t floats, const char *name) {
    if (buffer->len < floats * (Py_ssize_t)sizeof(float)) {
        PyErr_Format(PyExc_ValueError, "%s: %zd bytes, need %zd", name, buffer->len,
                     floats * (Py_ssize_t)sizeof(float));
        return 0;
    }
    return 1;
}

PyDoc_STRVAR(rows_doc,
"rows(guides, values, spatial, oidn, guide_luma, albedo_luma, out, radius, width, stride,\n"
"     rows, first, last, luma_weights, min_net_luma, min_albedo, avx2=True)\n\n"
"Output rows first … last−1 of a band of ``rows`` rows into ``out`` (rows×width×3).\n"
"``guides`` (9 planes) and ``values`` (5, or 8 with demodulation) are channel-first,\n"
"(rows + 2·radius)×stride per plane, zero-padded (pad()); ``spatial`` the (2r+1)² tap\n"
"exponents; ``oidn`` (rows×width×3), ``guide_luma`` and ``albedo_luma`` (rows×width;\n"
"the latter unused without demodulation) are of the output rows. All float32, C order.\n"
"``avx2`` False runs the plain copy of the code where the CPU has AVX2 + FMA too.");

static PyObject *rows(PyObject *self, PyObject *args) {
    Py_buffer guides, values, spatial, oidn, guide_luma, albedo_luma, out;
    int radius, width, band_rows, first, last;
    Py_ssize_t stride;
    int vectors = 1;  /* 0: the plain copy even where AVX2 is there (tests compare the two) */
    Band b;
    if (!PyArg_ParseTuple(args, "y*y*y*y*y*y*w*iiniii(fff)ff|p:rows", &guides, &values, &spatial,
                          &oidn, &guide_luma, &albedo_luma, &out, &radius, &width, &stride,
                          &band_rows, &first, &last, &b.luma_weights[0], &b.luma_weights[1],
                          &b.luma_weights[2], &b.min_net_luma, &b.min_albedo, &vectors))
        return NULL;
    const Py_ssize_t side = 2 * (Py_ssize_t)radius + 1, plane = (band_rows + side - 1) * stride;
    const Py_ssize_t pixels = (Py_ssize_t)band_rows * width;
    const int values_count = (int)(values.len / (Py_ssize_t)sizeof(float) / (plane ? plane : 1));
    int ok = 1;
    if (radius < 0 || width < 1 || band_rows < 0 || first < 0 || last > band_rows ||
        stride < width + 2 * (Py_ssize_t)radius + LANES - 1 ||
        (values_count != PLAIN_VALUES && values_count != DEMODULATED_VALUES)) {
        PyErr_SetString(PyExc_ValueError, "rows: inconsistent sizes");
        ok = 0;
    }
    ok = ok && has_floats(&guides, GUIDES * plane, "guides") &&
         has_floats(&values, values_count * plane, "values") &&
         has_floats(&spatial, side * side, "spatial") && has_floats(&oidn, 3 * pixels, "oidn") &&
         has_floats(&guide_luma, pixels, "guide_luma") && has_floats(&out, 3 * pixels, "out") &&
         (values_count == PLAIN_VALUES || has_floats(&albedo_luma, pixels, "albedo_luma"));
    if (ok) {
        b.guides = guides.buf, b.values = values.buf, b.spatial = spatial.buf;
        b.oidn = oidn.buf, b.guide_luma = guide_luma.buf, b.albedo_luma = albedo_luma.buf;
        b.out = out.buf, b.stride = stride, b.plane = plane, b.radius = radius;
        b.width = width, b.values_count = values_count;
        const int padded = (width + LANES - 1) / LANES * LANES;
        const size_t acc_floats = (size_t)values_count * (last > first ? last - first : 0) * padded;
        const size_t weights_floats = (size_t)(2 * radius + 1) * (padded + 2 * radius);
        float *acc = zeroed_scratch(acc_floats + 1);
        float *weights = zeroed_scratch(weights_floats);
        if (acc == NULL || weights == NULL) {
            PyErr_NoMemory();
            ok = 0;
        } else {
            Py_BEGIN_ALLOW_THREADS
#ifdef HAVE_AVX2_PATH
            if (vectors && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
                transfer_rows_avx2(&b, first, last, acc, weights, padded);
            else
#endif
                transfer_rows(&b, first, last, acc, weights, padded);
            Py_END_ALLOW_THREADS
        }
        free(acc);
        free(weights);
    }
    Py_buffer *all[] = {&guides, &values, &spatial, &oidn, &guide_luma, &albedo_luma, &out};
    for (size_t i = 0; i < sizeof all / sizeof *all; i++) PyBuffer_Release(all[i]);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

PyDoc_STRVAR(pad_doc,
"pad(source, planes, rows, width, channels, stride, plane_rows, top, left, scale, absolute)\n\n"
"Channel c of ``source`` (rows×width×channels, float32, C order) times ``scale``\n"
"(its absolute value with ``absolute``) into plane c of ``planes`` (channels ×\n"
"plane_rows × stride) from row ``top``, column ``left``; the rest is left as it is.");

static PyObject *pad(PyObject *self, PyObject *args) {
    Py_buffer source, planes;
    int rows, width, channels, plane_rows, top, left, absolute;
    Py_ssize_t stride;
    float scale;
    if (!PyArg_ParseTuple(args, "y*w*iiiniiifp:pad", &source, &planes, &rows, &width, &channels,
                          &stride, &plane_rows, &top, &left, &scale, &absolute))
        return NULL;
    const Py_ssize_t plane = (Py_ssize_t)plane_rows * stride;
    int ok = 1;
    if (rows < 0 || width < 0 || channels < 1 || top < 0 || left < 0 || top + rows > plane_rows ||
        left + width > stride) {
        PyErr_SetString(PyExc_ValueError, "pad: inconsistent sizes");
        ok = 0;
    }
    ok = ok && has_floats(&source, (Py_ssize_t)rows * width * channels, "source") &&
         has_floats(&planes, channels * plane, "planes");
    if (ok) {
        const float *src = source.buf;
        float *dst = planes.buf;
        Py_BEGIN_ALLOW_THREADS
        for (int y = 0; y < rows; y++)
            for (int c = 0; c < channels; c++) {
                float *to = dst + c * plane + (top + y) * stride + left;
                const float *from = src + (Py_ssize_t)y * width * channels + c;
                for (int x = 0; x < width; x++) {
                    const float v = from[(Py_ssize_t)x * channels] * scale;
                    to[x] = absolute ? (v < 0.0f ? -v : v) : v;
                }
            }
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&source);
    PyBuffer_Release(&planes);
    if (!ok) return NULL;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"rows", rows, METH_VARARGS, rows_doc},
    {"pad", pad, METH_VARARGS, pad_doc},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "specdenoise._transfer",
    "The chroma transfer's compiled window sums (see _transfer.c).", -1, methods,
};

/* LANES is exported so that Python sizes the planes' padding from this one definition. */
PyMODINIT_FUNC PyInit__transfer(void) {
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "LANES", LANES) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}
