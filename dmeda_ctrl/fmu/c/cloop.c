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

/* Ops i0 .. i1-1: copies, get/set calls, doStep from t by h.  0, or the first failing call's
 * status with *fail its index. */
static inline int cl_ops(const op_t *ops, int i0, int i1, double t, double h, int *fail) {
    for (int i = i0; i < i1; ++i) {
        const op_t *o = &ops[i];
        int s;
        if (o->kind == OP_COPY) { memcpy(o->a, o->b, o->n); continue; }
        if (o->kind == OP_STEP) s = ((step_f)o->fn)(o->c, t, h, 1);
        else s = ((xfer_f)o->fn)(o->c, (const unsigned int *)o->a, o->n, o->b);
        if (s > 1) { *fail = i; return s; }
    }
    return 0;
}

/* Row k of every record array: a copy of its live view. */
static inline void cl_record(const op_t *rec, int n_rec, long k) {
    for (int i = 0; i < n_rec; ++i) {
        const op_t *o = &rec[i];
        memcpy((char *)o->a + (size_t)k * o->n, o->b, o->n);
    }
}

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
        int i, s;
        if ((s = cl_ops(ex, 0, n_ex, t, h, &i))) { *fail_k = k; *fail_op = i; return s; }
        cl_record(rec, n_rec, k);
        if (k == n_final) break;
        if ((s = cl_ops(adv, 0, n_adv, t, h, &i))) { *fail_k = k; *fail_op = n_ex + n_rec + i; return s; }
    }
    return 0;
}

/* Parallel stepping (threads > 1): the advance ops of a step dealt to a pool of worker threads
 * that outlive the chunks of one run.  A step is a sequence of phases (Jacobi: one; Gauss-Seidel:
 * its waves).  A phase first runs its pull ops (Gauss-Seidel: the copies and sets into its
 * blocks, in sequence order) on the caller's thread, then its blocks, dealt in contiguous chunks:
 * the caller's thread runs chunk 0, worker j chunk j + 1.  A block's op range is contiguous (its
 * doStep and its reads).  Each block's calls are exactly those of the serial loop, in the same
 * order, so the same numbers.
 *
 * A phase is handed over by storing its generation in the worker's word (release), and its end
 * by the worker storing the same generation in its done word: both sides spin for up to
 * SPIN_NS on these words, then sleep on the worker's condition variable.  Under a hypervisor a
 * sleeping thread is woken by an interrupt between CPUs (tens of microseconds), which is what
 * the spinning avoids while phases follow each other; between chunks (the caller's checks in
 * Python) and after a run the workers sleep, so they take no CPU from anyone.  A worker with
 * no block in a phase is not woken for it.  A chunk whose worker has not begun it when the
 * caller's own chunk is done is run by the caller (each side claims it with a compare-and-swap
 * on the worker's claimed word; one wins): on a machine whose other CPUs are busy, a phase
 * then costs about what it costs on one thread, not a wait for the scheduler.
 *
 * A failing call (status > 1) ends that block's ops; the thread goes on with its next block, as
 * the Python stepper does.  After the phase, the failure first in sequence order is returned,
 * with the number of blocks that failed in it, and the later phases of the step are not run.
 * A failing pull ends the step at once. */
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

#define SPIN_NS 200000L /* 0.2 ms */
#define CACHE_LINE 128

typedef struct {
    _Alignas(CACHE_LINE) atomic_long go; /* generation to run; -1: end */
    _Alignas(CACHE_LINE) atomic_long done;
    atomic_long claimed; /* the last generation whose chunk was taken (by the worker or the caller) */
    atomic_int sleeping; /* the worker sleeps (or is about to) on cv */
    atomic_int waiter;   /* the caller sleeps waiting for done */
    pthread_mutex_t mu;
    pthread_cond_t cv;      /* the worker waits here for go */
    pthread_cond_t done_cv; /* the caller waits here for done */
    pthread_t thread;
    struct cloop_pool *pool;
    int j;            /* its chunk: j + 1 */
    int failed;       /* blocks that failed in the step */
    int fail_op, status; /* its first failure (op index into adv) */
} cloop_worker;

typedef struct cloop_pool {
    const op_t *adv;
    const int *block_start; /* n_blocks + 1 op offsets */
    const int *pulls;       /* per phase: first and one-past-last pull op */
    const int *chunk_start; /* per phase: n_workers + 2 block indices */
    int n_phases, n_workers;
    int phase;   /* the phase being run (written before go is stored) */
    double t, h; /* the step being run (idem) */
    cloop_worker *w;
} cloop_pool;

/* the first block of chunk c (0: the caller's) of the phase being run */
static inline int cl_chunk(const cloop_pool *p, int c) {
    return p->chunk_start[p->phase * (p->n_workers + 2) + c];
}

static long cl_now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long)ts.tv_sec * 1000000000L + ts.tv_nsec;
}

static inline void cl_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#elif defined(__aarch64__)
    __asm__ __volatile__("yield");
#endif
}

/* run blocks b0 .. b1-1 of the step: the count of those that failed, the first's op and status */
static int cl_blocks(const cloop_pool *p, int b0, int b1, int *fail_op, int *status) {
    int failed = 0;
    for (int b = b0; b < b1; ++b) {
        /* a failed call ends its block's ops */
        int i, s = cl_ops(p->adv, p->block_start[b], p->block_start[b + 1], p->t, p->h, &i);
        if (s) {
            if (!failed) { *fail_op = i; *status = s; }
            ++failed;
        }
    }
    return failed;
}

/* Take the chunk of generation g: the worker, or the caller when the worker has not begun it
 * by the time the caller's own chunk is done (a worker whose CPU runs something else, or that
 * is still waking).  Generations only grow: whether this side took it. */
static inline int cl_claim(cloop_worker *w, long g) {
    long c = atomic_load(&w->claimed);
    while (c < g)
        if (atomic_compare_exchange_weak(&w->claimed, &c, g)) return 1;
    return 0;
}

/* blocks that failed in a chunk, folded into the phase's count and its first failure */
static inline void cl_fold(int *failed, int *op, int *status, int f, int f_op, int f_status) {
    if (!f) return;
    if (!*failed || f_op < *op) { *op = f_op; *status = f_status; }
    *failed += f;
}

static void *cl_worker_main(void *arg) {
    cloop_worker *w = (cloop_worker *)arg;
    long seen = 0;
    for (;;) {
        long g = atomic_load_explicit(&w->go, memory_order_acquire);
        if (g == seen) {
            long until = cl_now_ns() + SPIN_NS;
            int spins = 0;
            while ((g = atomic_load_explicit(&w->go, memory_order_acquire)) == seen) {
                cl_relax();
                if (++spins % 256 == 0 && cl_now_ns() > until) break;
            }
            if (g == seen) {
                pthread_mutex_lock(&w->mu);
                atomic_store(&w->sleeping, 1);
                while ((g = atomic_load_explicit(&w->go, memory_order_acquire)) == seen)
                    pthread_cond_wait(&w->cv, &w->mu);
                atomic_store(&w->sleeping, 0);
                pthread_mutex_unlock(&w->mu);
            }
        }
        if (g < 0) return NULL;
        seen = g;
        if (!cl_claim(w, g)) continue; /* the caller ran this chunk: it was late */
        w->failed = cl_blocks(w->pool, cl_chunk(w->pool, w->j + 1), cl_chunk(w->pool, w->j + 2),
                              &w->fail_op, &w->status);
        atomic_store(&w->done, g); /* sequentially consistent: not reordered with the load of waiter */
        if (atomic_load(&w->waiter)) {
            pthread_mutex_lock(&w->mu);
            pthread_cond_broadcast(&w->done_cv);
            pthread_mutex_unlock(&w->mu);
        }
    }
}

static void cl_wake(cloop_worker *w, long g) {
    atomic_store(&w->go, g); /* sequentially consistent: not reordered with the load of sleeping */
    if (atomic_load(&w->sleeping)) {
        pthread_mutex_lock(&w->mu);
        pthread_cond_signal(&w->cv);
        pthread_mutex_unlock(&w->mu);
    }
}

static void cl_wait(cloop_worker *w, long g) {
    long until = cl_now_ns() + SPIN_NS;
    int spins = 0;
    while (atomic_load_explicit(&w->done, memory_order_acquire) != g) {
        cl_relax();
        if (++spins % 256 == 0 && cl_now_ns() > until) {
            pthread_mutex_lock(&w->mu);
            atomic_store(&w->waiter, 1);
            while (atomic_load_explicit(&w->done, memory_order_acquire) != g)
                pthread_cond_wait(&w->done_cv, &w->mu);
            atomic_store(&w->waiter, 0);
            pthread_mutex_unlock(&w->mu);
            return;
        }
    }
}

/* A pool of n_chunks - 1 worker threads for steps of n_phases phases: phase f runs the pull ops
 * pulls[2f] .. pulls[2f+1]-1, then its chunk c the blocks chunk_start[f*(n_chunks+1) + c] ..
 * chunk_start[f*(n_chunks+1) + c+1]-1 (chunk 0: the caller's).  NULL if a thread cannot be
 * started (none is left running). */
__attribute__((visibility("default"))) cloop_pool *dmeda_cloop_pool_new(
    const op_t *adv, const int *block_start, const int *pulls, const int *chunk_start, int n_phases,
    int n_chunks)
{
    cloop_pool *p = calloc(1, sizeof(cloop_pool));
    if (!p) return NULL;
    p->adv = adv;
    p->block_start = block_start;
    p->pulls = pulls;
    p->chunk_start = chunk_start;
    p->n_phases = n_phases;
    p->n_workers = n_chunks - 1;
    p->w = aligned_alloc(CACHE_LINE, sizeof(cloop_worker) * (size_t)(p->n_workers > 0 ? p->n_workers : 1));
    if (!p->w) { free(p); return NULL; }
    memset(p->w, 0, sizeof(cloop_worker) * (size_t)(p->n_workers > 0 ? p->n_workers : 1));
    int started = 0;
    for (int j = 0; j < p->n_workers; ++j) {
        cloop_worker *w = &p->w[j];
        w->pool = p;
        w->j = j;
        pthread_mutex_init(&w->mu, NULL);
        pthread_cond_init(&w->cv, NULL);
        pthread_cond_init(&w->done_cv, NULL);
        if (pthread_create(&w->thread, NULL, cl_worker_main, w) != 0) break;
        ++started;
    }
    if (started < p->n_workers) {
        for (int j = 0; j < started; ++j) cl_wake(&p->w[j], -1);
        for (int j = 0; j < started; ++j) pthread_join(p->w[j].thread, NULL);
        free(p->w);
        free(p);
        return NULL;
    }
    return p;
}

__attribute__((visibility("default"))) void dmeda_cloop_pool_free(cloop_pool *p) {
    if (!p) return;
    for (int j = 0; j < p->n_workers; ++j) cl_wake(&p->w[j], -1);
    for (int j = 0; j < p->n_workers; ++j) {
        pthread_join(p->w[j].thread, NULL);
        pthread_mutex_destroy(&p->w[j].mu);
        pthread_cond_destroy(&p->w[j].cv);
        pthread_cond_destroy(&p->w[j].done_cv);
    }
    free(p->w);
    free(p);
}

/* One phase of the step being run: its pulls, then its chunks.  0, or the failing status with
 * *fail_op (into adv) and *n_failed. */
static int cl_phase(cloop_pool *p, int f, int *fail_op, int *n_failed) {
    static atomic_long generation = 0; /* one count for every pool: a phase's number, never reused */
    int s = cl_ops(p->adv, p->pulls[2 * f], p->pulls[2 * f + 1], p->t, p->h, fail_op);
    if (s) { *n_failed = 1; return s; }
    p->phase = f;
    long g = atomic_fetch_add(&generation, 1) + 1;
    for (int j = 0; j < p->n_workers; ++j)
        if (cl_chunk(p, j + 1) < cl_chunk(p, j + 2)) cl_wake(&p->w[j], g);
    int op = -1, status = 0;
    int failed = cl_blocks(p, cl_chunk(p, 0), cl_chunk(p, 1), &op, &status);
    for (int j = 0; j < p->n_workers; ++j) {
        cloop_worker *w = &p->w[j];
        int b0 = cl_chunk(p, j + 1), b1 = cl_chunk(p, j + 2);
        if (b0 == b1) continue;
        if (cl_claim(w, g)) { /* not begun: run here rather than wait */
            int its_op = -1, its_status = 0;
            int its_failed = cl_blocks(p, b0, b1, &its_op, &its_status);
            cl_fold(&failed, &op, &status, its_failed, its_op, its_status);
            continue;
        }
        cl_wait(w, g);
        cl_fold(&failed, &op, &status, w->failed, w->fail_op, w->status);
    }
    *fail_op = op;
    *n_failed = failed;
    return failed ? status : 0;
}

/* As dmeda_cloop_run, the advance ops run by the pool, phase after phase; *n_failed: the blocks
 * that failed in the failing phase (the returned failure is the first of them in sequence order). */
__attribute__((visibility("default"))) int dmeda_cloop_run_parallel(
    cloop_pool *p, const op_t *ex, int n_ex, const op_t *rec, int n_rec, double t0, double h,
    long k0, long k1, long n_final, long *fail_k, int *fail_op, int *n_failed)
{
    for (long k = k0; k <= k1; ++k) {
        if (k == k1 && k1 != n_final) break;
        double t = t0 + (double)k * h;
        int i, s;
        if ((s = cl_ops(ex, 0, n_ex, t, h, &i))) { *fail_k = k; *fail_op = i; *n_failed = 1; return s; }
        cl_record(rec, n_rec, k);
        if (k == n_final) break;
        p->t = t;
        p->h = h;
        for (int f = 0; f < p->n_phases; ++f) {
            if ((s = cl_phase(p, f, &i, n_failed))) { *fail_k = k; *fail_op = n_ex + n_rec + i; return s; }
        }
    }
    return 0;
}
