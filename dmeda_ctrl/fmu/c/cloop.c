/* The co-simulation master's communication steps as one compiled loop (dmeda_ctrl.fmu.cloop).
 *
 * A step is a fixed program of operations prepared in Python: array copies (connections),
 * FMI 2 get/set calls on prepared value-reference and value arrays, the record copies and
 * fmi2DoStep. The same calls in the same order as the Python loop, so the same numbers. */
#include <stddef.h>
#include <string.h>

typedef int (*xfer_f)(void *c, const unsigned int *vr, size_t n, void *values);
typedef int (*step_f)(void *c, double t, double h, int no_prior);

enum { OP_COPY = 0, OP_XFER = 1, OP_STEP = 2, OP_RECORD = 3 };

typedef struct {
    int kind;
    void *fn;  /* xfer_f or step_f */
    void *c;   /* fmi2Component */
    void *a;   /* COPY/RECORD: destination; XFER: value references */
    void *b;   /* COPY/RECORD: source; XFER: values */
    size_t n;  /* COPY/RECORD: bytes; XFER: number of value references */
} op_t;

/* Run steps k0..k1-1 (exchange at t_k, record row k, advance), then, when k1 == n_final,
 * the exchange and record at t_n. Advance ops: Gauss-Seidel input copies and sets, doStep,
 * reads. Returns 0, or the failing status with *fail_k and
 * *fail_op (index into the concatenation exchange | record | advance). */
__attribute__((visibility("default"))) int dmeda_cloop_run(
    const op_t *ex, int n_ex, const op_t *rec, int n_rec, const op_t *adv, int n_adv,
    double t0, double h, long k0, long k1, long n_final, long *fail_k, int *fail_op)
{
    for (long k = k0; k <= k1; ++k) {
        if (k == k1 && k1 != n_final) break;
        double t = t0 + (double)k * h;
        for (int i = 0; i < n_ex; ++i) {
            const op_t *o = &ex[i];
            if (o->kind == OP_COPY) {
                memcpy(o->a, o->b, o->n);
            } else {
                int s = ((xfer_f)o->fn)(o->c, (const unsigned int *)o->a, o->n, o->b);
                if (s > 1) { *fail_k = k; *fail_op = i; return s; }
            }
        }
        for (int i = 0; i < n_rec; ++i) {
            const op_t *o = &rec[i];
            memcpy((char *)o->a + (size_t)k * o->n, o->b, o->n);
        }
        if (k == n_final) break;
        for (int i = 0; i < n_adv; ++i) {
            const op_t *o = &adv[i];
            int s;
            if (o->kind == OP_COPY) { memcpy(o->a, o->b, o->n); continue; }
            if (o->kind == OP_STEP) s = ((step_f)o->fn)(o->c, t, h, 1);
            else s = ((xfer_f)o->fn)(o->c, (const unsigned int *)o->a, o->n, o->b);
            if (s > 1) { *fail_k = k; *fail_op = n_ex + n_rec + i; return s; }
        }
    }
    return 0;
}
