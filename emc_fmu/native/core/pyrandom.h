/* pyrandom.h: the pseudo-random generator of CPython's `random` module, bit for bit.
 *
 * py_random_seed(r, n) gives the state of random.Random(n) for an integer n (CPython seeds the
 * Mersenne Twister MT19937 with init_by_array over the 32-bit words of |n|); py_random_random is
 * random.random() (53-bit doubles from two 32-bit outputs) and py_random_gauss is
 * random.gauss(mu, sigma), including the second value it keeps for the next call (gauss_next).
 * So a seeded C model draws exactly the numbers its Python twin draws.
 *
 * C99, <stdint.h> and <math.h> only; no global state.
 */
#ifndef EMC_PYRANDOM_H
#define EMC_PYRANDOM_H

#include <stdint.h>

#define PY_RANDOM_N 624

typedef struct {
    uint32_t mt[PY_RANDOM_N];
    int32_t index;          /* next word of mt to temper (PY_RANDOM_N: regenerate first) */
    int32_t has_gauss_next; /* 1 when gauss_next holds the value random.gauss keeps */
    double gauss_next;
} py_random;

/* random.Random(seed): any int64 seed (the sign is ignored, as CPython does). */
void py_random_seed(py_random *r, int64_t seed);

/* random.random(): a double in [0, 1). */
double py_random_random(py_random *r);

/* random.gauss(mu, sigma). */
double py_random_gauss(py_random *r, double mu, double sigma);

#endif
