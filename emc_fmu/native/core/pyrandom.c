/* pyrandom.c: CPython's random.Random (MT19937, random(), gauss()), bit for bit.
 *
 * The generator is the one of CPython's Modules/_randommodule.c (the reference MT19937 of
 * Matsumoto and Nishimura, seeded with init_by_array over the 32-bit words of |seed|, least
 * significant word first); random() is its genrand_res53 and gauss() is Lib/random.py's
 * Random.gauss (Box-Muller pairs, the second value kept in gauss_next).
 */
#include <math.h>
#include <stdint.h>

#include "pyrandom.h"

#define MT_M 397
#define MT_MATRIX_A 0x9908b0dfU
#define MT_UPPER_MASK 0x80000000U
#define MT_LOWER_MASK 0x7fffffffU

/* 2 pi as Lib/random.py's TWOPI = 2.0 * _pi (the double nearest pi, doubled: exact). */
static const double PY_TWOPI = 2.0 * 0x1.921fb54442d18p+1;

static void init_genrand(py_random *r, uint32_t s)
{
    uint32_t *mt = r->mt;
    int i;
    mt[0] = s;
    for (i = 1; i < PY_RANDOM_N; i++) {
        mt[i] = (uint32_t)((uint32_t)1812433253U * (mt[i - 1] ^ (mt[i - 1] >> 30))
                           + (uint32_t)i);
    }
    r->index = PY_RANDOM_N;
}

static void init_by_array(py_random *r, const uint32_t *key, int key_length)
{
    uint32_t *mt = r->mt;
    int i = 1, j = 0, k;
    init_genrand(r, 19650218U);
    k = PY_RANDOM_N > key_length ? PY_RANDOM_N : key_length;
    for (; k; k--) {
        mt[i] = (uint32_t)((mt[i] ^ (uint32_t)((mt[i - 1] ^ (mt[i - 1] >> 30)) * (uint32_t)1664525U))
                           + key[j] + (uint32_t)j);
        i++;
        j++;
        if (i >= PY_RANDOM_N) {
            mt[0] = mt[PY_RANDOM_N - 1];
            i = 1;
        }
        if (j >= key_length) {
            j = 0;
        }
    }
    for (k = PY_RANDOM_N - 1; k; k--) {
        mt[i] = (uint32_t)((mt[i] ^ (uint32_t)((mt[i - 1] ^ (mt[i - 1] >> 30))
                                               * (uint32_t)1566083941U))
                           - (uint32_t)i);
        i++;
        if (i >= PY_RANDOM_N) {
            mt[0] = mt[PY_RANDOM_N - 1];
            i = 1;
        }
    }
    mt[0] = 0x80000000U;
}

static uint32_t genrand_uint32(py_random *r)
{
    static const uint32_t mag01[2] = {0x0U, MT_MATRIX_A};
    uint32_t *mt = r->mt;
    uint32_t y;
    if (r->index < 0 || r->index >= PY_RANDOM_N) {
        int kk;
        for (kk = 0; kk < PY_RANDOM_N - MT_M; kk++) {
            y = (mt[kk] & MT_UPPER_MASK) | (mt[kk + 1] & MT_LOWER_MASK);
            mt[kk] = mt[kk + MT_M] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        for (; kk < PY_RANDOM_N - 1; kk++) {
            y = (mt[kk] & MT_UPPER_MASK) | (mt[kk + 1] & MT_LOWER_MASK);
            mt[kk] = mt[kk + (MT_M - PY_RANDOM_N)] ^ (y >> 1) ^ mag01[y & 0x1U];
        }
        y = (mt[PY_RANDOM_N - 1] & MT_UPPER_MASK) | (mt[0] & MT_LOWER_MASK);
        mt[PY_RANDOM_N - 1] = mt[MT_M - 1] ^ (y >> 1) ^ mag01[y & 0x1U];
        r->index = 0;
    }
    y = mt[r->index++];
    y ^= (y >> 11);
    y ^= (y << 7) & 0x9d2c5680U;
    y ^= (y << 15) & 0xefc60000U;
    y ^= (y >> 18);
    return y;
}

void py_random_seed(py_random *r, int64_t seed)
{
    /* |seed| without overflow for INT64_MIN, split into 32-bit words from the right */
    uint64_t u = seed < 0 ? (uint64_t)0 - (uint64_t)seed : (uint64_t)seed;
    uint32_t key[2];
    int used;
    key[0] = (uint32_t)(u & 0xffffffffU);
    key[1] = (uint32_t)(u >> 32);
    used = key[1] != 0 ? 2 : 1;     /* CPython: max(1, ceil(bits / 32)) words */
    init_by_array(r, key, used);
    r->has_gauss_next = 0;
    r->gauss_next = 0.0;
}

double py_random_random(py_random *r)
{
    uint32_t a = genrand_uint32(r) >> 5, b = genrand_uint32(r) >> 6;
    return ((double)a * 67108864.0 + (double)b) * (1.0 / 9007199254740992.0);
}

double py_random_gauss(py_random *r, double mu, double sigma)
{
    double z;
    if (r->has_gauss_next) {
        z = r->gauss_next;
        r->has_gauss_next = 0;
        r->gauss_next = 0.0;
    } else {
        double x2pi = py_random_random(r) * PY_TWOPI;
        double g2rad = sqrt(-2.0 * log(1.0 - py_random_random(r)));
        z = cos(x2pi) * g2rad;
        r->gauss_next = sin(x2pi) * g2rad;
        r->has_gauss_next = 1;
    }
    return mu + z * sigma;
}
