/* The writer threads of streamed tables (dmeda_ctrl.fmu.csvstream), included by csvfmt.c.
 *
 * dmeda_csv_stream_open hands a table to a writer thread that opens its file (a new one, or an
 * existing one it empties) and writes the header there, off the caller's path, then formats the
 * rows said ready (dmeda_csv_stream_ready), a block of at most block_rows at a time (a whole
 * one, unless fewer rows have waited TAKE_REST_NS: a producer that pauses or has ended), and
 * appends them, never taking rows beyond the limit (lowered by dmeda_csv_stream_steal).  It needs
 * no Python and no GIL, so the stepping loop is never kept waiting by it.  A non-finite value
 * or a failed write stops it before anything of that block is written; the state says which
 * (dmeda_csv_stream_facts).  dmeda_csv_stream_stop makes it take no new block and waits until
 * it has left the table.  dmeda_csv_stream_commit ends the table where the producer says and,
 * when little is left, leaves the writer the rest and the end of the file: it writes what is
 * left, closes the file and renames it into place, while the producer goes on (stop then
 * waits for that); more is shared: the writer goes on from the front, the closing thread
 * takes blocks from the back (dmeda_csv_stream_steal) until they meet, so neither waits for
 * the other whenever it starts.
 *
 * The threads outlive their tables: a thread whose table is done parks (at most MAX_PARKED
 * wait, but one taken for a table it could not serve goes back; more end) and the next
 * table takes it, so a table costs neither a thread's start nor its join.  Waiting is
 * spinning first: a thread waiting for rows checks for them for up to
 * SPIN_ROWS_NS before it sleeps, and the closing thread waits for the writer's last block the
 * same way.  A sleeping thread on another CPU is woken by an interrupt between CPUs, which under
 * a hypervisor costs the waking thread some ten microseconds each time: a stepping loop that
 * readies a block every 0.1 ms would pay for it in every block.  After a fork, the child has
 * none of the parent's threads: its pool starts empty, and a table opened by the parent is
 * neither waited for nor freed there. */

#include <fcntl.h>
#include <sched.h>
#include <stddef.h>
#include <stdio.h> /* rename */
#include <sys/stat.h>
#include <sys/types.h>

#define MAX_PARKED 4
#define CACHE_LINE 128 /* two 64-byte lines: x86's adjacent-line prefetcher fetches pairs */
#define SPIN_ROWS_NS 500000L /* a writer waiting for rows: spins this long, then sleeps */
#define SPIN_DONE_NS 2000000L /* the closing thread waiting for the last block (0.1 ms or so) */
#define TAKE_REST_NS 50000L   /* a writer with fewer rows than a block waits this long for more */

typedef struct csv_worker csv_worker;

typedef struct {
    /* The producer's words, first and in this order (at the handle's address): ready, stored
       by the producer with no call and no lock (spun on by the writer with atomic loads);
       writer_sleeps and err, read by it the same way (either set: it calls
       dmeda_csv_stream_ready, which wakes the writer or reports the error).  A wake-up the
       writer misses that way (it began to sleep as ready was stored) comes with the next call:
       the producer's next rows, or the close. */
    _Alignas(CACHE_LINE) long ready;
    long writer_sleeps;
    long err; /* 0, an errno, -1 non-finite (row*ncols+col in bad), -2 memory */
    /* the rest on lines of their own: the writer's stores there (its rows taken, the lock)
       do not take from the producer the line it reads after every chunk of steps, and the
       table (allocated aligned) shares no line with whatever the heap puts beside it, which
       the stepping loop might write while the writer spins (false sharing, a cost that would
       change from one process to the next with the heap's layout) */
    _Alignas(CACHE_LINE) int ncols;
    const char **cols;
    intptr_t *strides;
    intptr_t *kinds;
    int fd, create;         /* fd: -1 until the writer has opened the file */
    char *path, *header;    /* the file and its first line (copies) */
    long header_len;
    long block_rows;
    pid_t pid; /* the process that opened it (a forked child does not wait for its writer) */
    pthread_mutex_t mu;
    pthread_cond_t cv; /* both the writer and the closing thread wait on it */
    /* shared with the spinning side: written with atomic stores (under mu), spun on with atomic loads */
    long limit;
    int stop, finish, done, aborted; /* finish: take what is left up to the limit, then end;
                                        done: the writer left; aborted: stopped "now" */
    long taken;              /* the writer's (read by the others under mu) */
    int closer_sleeps;
    long bad, bytes, batches, cpu_ns;
    const char *target; /* dmeda_csv_stream_commit's: renamed onto when all is written (the caller's) */
    long renamed;       /* -1: not renamed; 0: renamed onto target; an errno: closing or renaming failed */
} csv_stream;

_Static_assert(offsetof(csv_stream, ready) == 0 && offsetof(csv_stream, err) == 2 * sizeof(long),
               "the producer's words are the first three longs, at the handle's address");
_Static_assert(sizeof(csv_stream) % CACHE_LINE == 0, "the table takes whole lines");

struct csv_worker {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    csv_stream *job; /* the table to write; NULL while parked */
    int sleeping;
    char *buf;
    size_t buf_size;
    csv_worker *next; /* in the parked list */
};

static pthread_mutex_t pool_mu = PTHREAD_MUTEX_INITIALIZER;
static csv_worker *parked = NULL;
static int parked_count = 0;
static pthread_once_t pool_once = PTHREAD_ONCE_INIT;

static void pool_after_fork_child(void) {
    /* the parked threads were not copied: forget them (their memory is left, not freed) */
    pthread_mutex_init(&pool_mu, NULL);
    parked = NULL;
    parked_count = 0;
}

static void pool_init(void) { pthread_atfork(NULL, NULL, pool_after_fork_child); }

static inline void cpu_relax(void) {
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#elif defined(__aarch64__)
    __asm__ __volatile__("yield");
#endif
}

static long now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long)ts.tv_sec * 1000000000L + ts.tv_nsec;
}

#define LOAD(x) __atomic_load_n(&(x), __ATOMIC_ACQUIRE)
#define STORE(x, v) __atomic_store_n(&(x), (v), __ATOMIC_RELEASE)

static int write_all(int fd, const char *p, long n) {
    while (n > 0) {
        ssize_t w = write(fd, p, (size_t)n);
        if (w < 0) {
            if (errno == EINTR) continue;
            return errno ? errno : EIO;
        }
        if (w == 0) return EIO; /* no progress: an error, not a loop without end */
        p += w;
        n -= (long)w;
    }
    return 0;
}

/* Whether the writer has a whole block to take (or all that is left before the limit): it
   takes no less, so a producer whose chunks are small still gets whole blocks written. */
static int block_due(long ready, long limit, long taken, long block_rows) {
    long end = ready < limit ? ready : limit, left = limit - taken, avail = end - taken;
    return avail > 0 && avail >= (left < block_rows ? left : block_rows);
}

/* Round n of a spin-wait: a pause; now and then the clock (0 once *until* has passed) and the
   CPU given up, for the thread waited for may be waiting for this very CPU (both on one:
   without it, the whole spin would pass before that thread ran). */
static int spin_round(unsigned n, long until) {
    cpu_relax();
    if (n % 64 == 0) {
        if (now_ns() > until) return 0;
        if (n % 256 == 0) sched_yield();
    }
    return 1;
}

/* Spin until the writer has something to do: a whole block, the stop or the finish (1), or
   rows fewer than a block with TAKE_REST_NS spent waiting (2: the producer has paused or
   ended, and they are taken as they are rather than left for the close); 0 once *until* has
   passed. */
static int spin_for_rows(csv_stream *s, long until) {
    long rest_at = now_ns() + TAKE_REST_NS;
    for (unsigned n = 1;; n++) {
        long ready = LOAD(s->ready), limit = LOAD(s->limit);
        if (LOAD(s->stop) || LOAD(s->finish) || block_due(ready, limit, s->taken, s->block_rows)) return 1;
        if (n % 64 == 0 && (ready < limit ? ready : limit) > s->taken && now_ns() > rest_at) return 2;
        if (!spin_round(n, until)) return 0;
    }
}

/* With s->mu held: wait until there is a block to take (or rows that waited: see
   spin_for_rows), or the stop or the finish. */
static void wait_for_rows(csv_stream *s) {
    while (!s->stop && !s->finish && !block_due(s->ready, s->limit, s->taken, s->block_rows)) {
        pthread_mutex_unlock(&s->mu);
        int due = spin_for_rows(s, now_ns() + SPIN_ROWS_NS);
        pthread_mutex_lock(&s->mu);
        if (due == 2) return; /* fewer rows than a block, waiting: taken as they are */
        if (due || s->stop || s->finish || block_due(s->ready, s->limit, s->taken, s->block_rows)) continue;
        STORE(s->writer_sleeps, 1);
        __atomic_thread_fence(__ATOMIC_SEQ_CST); /* the store seen before ready is read again */
        if (block_due(LOAD(s->ready), s->limit, s->taken, s->block_rows)) { /* stored meanwhile */
            STORE(s->writer_sleeps, 0);
            continue;
        }
        pthread_cond_wait(&s->cv, &s->mu);
        STORE(s->writer_sleeps, 0);
    }
}

/* Open the file (O_EXCL when new; an existing one emptied if it is not) and write the header;
   0 or an errno.  *fd is the descriptor (-1 if it could not be opened). */
static int open_file(const csv_stream *s, int *fd) {
    *fd = open(s->path, O_WRONLY | O_CLOEXEC | (s->create ? O_CREAT | O_EXCL : 0), 0666);
    if (*fd < 0) return errno ? errno : EIO;
    struct stat st;
    if (!s->create && (fstat(*fd, &st) != 0 || (st.st_size > 0 && ftruncate(*fd, 0) != 0))) return errno ? errno : EIO;
    return write_all(*fd, s->header, s->header_len);
}

/* Write the table until it is stopped, finished or fails; then mark it done (never touched again). */
static void stream_work(csv_stream *s, char *buf) {
    struct timespec t0, t1;
    int timed = clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0) == 0, fd = -1, err = 0;
    int skip = LOAD(s->aborted); /* abandoned before it began: no file */
    if (!skip) err = open_file(s, &fd); /* not under mu: the producer never waits for it */
    pthread_mutex_lock(&s->mu);
    s->fd = fd;
    if (err) {
        s->err = err;
    } else if (!skip) {
        s->bytes = s->header_len;
    }
    while (!s->err && !skip) {
        wait_for_rows(s);
        long end = s->ready < s->limit ? s->ready : s->limit;
        if (s->stop || end - s->taken <= 0) break;
        long r0 = s->taken, r1 = end - r0 > s->block_rows ? r0 + s->block_rows : end;
        s->taken = r1;
        pthread_mutex_unlock(&s->mu);
        long bad = -1;
        long size = dmeda_csv_rows(s->ncols, r0, r1 - r0, (const char *const *)s->cols, s->strides, s->kinds, buf, &bad);
        err = size >= 0 ? write_all(fd, buf, size) : 0;
        pthread_mutex_lock(&s->mu);
        if (size == -1) {
            s->err = -1;
            s->bad = r0 * s->ncols + bad;
        } else if (size < 0) {
            s->err = -2;
        } else if (err) {
            s->err = err;
        } else {
            s->bytes += size;
            s->batches++;
        }
        if (s->err) break;
    }
    if (!s->err && !skip && s->target && s->finish && !s->stop && s->taken >= s->limit) {
        /* committed and all written: close the file and rename it into place here, while the
           producer goes on (not under mu: the others never wait for a system call) */
        const char *target = s->target;
        pthread_mutex_unlock(&s->mu);
        int done = close(fd) == 0 ? 0 : (errno ? errno : EIO); /* closed even when it fails */
        if (!done && rename(s->path, target) != 0) done = errno ? errno : EIO;
        pthread_mutex_lock(&s->mu);
        s->fd = -1;
        s->renamed = done;
    }
    if (timed && clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1) == 0)
        s->cpu_ns = (long)(t1.tv_sec - t0.tv_sec) * 1000000000L + (t1.tv_nsec - t0.tv_nsec);
    STORE(s->stop, 1);
    STORE(s->done, 1);
    if (s->closer_sleeps) pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu); /* the last touch of s */
}

/* Park w (1), or 0 when MAX_PARKED already wait (then the thread ends); with force, park it
   all the same (a thread waiting for a job, taken from the pool and not given one: back it goes,
   or it would wait for ever outside the pool). */
static int park(csv_worker *w, int force) {
    pthread_mutex_lock(&w->mu);
    w->job = NULL;
    pthread_mutex_unlock(&w->mu);
    pthread_mutex_lock(&pool_mu);
    int ok = force || parked_count < MAX_PARKED;
    if (ok) {
        w->next = parked;
        parked = w;
        parked_count++;
    }
    pthread_mutex_unlock(&pool_mu);
    return ok;
}

static void *worker_main(void *arg) {
    csv_worker *w = arg;
    for (;;) {
        pthread_mutex_lock(&w->mu);
        while (w->job == NULL) {
            w->sleeping = 1;
            pthread_cond_wait(&w->cv, &w->mu);
            w->sleeping = 0;
        }
        csv_stream *s = w->job;
        pthread_mutex_unlock(&w->mu);
        stream_work(s, w->buf);
        if (!park(w, 0)) break;
    }
    pthread_mutex_destroy(&w->mu);
    pthread_cond_destroy(&w->cv);
    free(w->buf);
    free(w);
    return NULL;
}

/* A parked thread (its buffer grown to need bytes) given job s, or a new one; 0 when none can be had. */
static int hand_over(csv_stream *s, size_t need) {
    pthread_once(&pool_once, pool_init);
    pthread_mutex_lock(&pool_mu);
    csv_worker *w = parked;
    if (w) {
        parked = w->next;
        parked_count--;
    }
    pthread_mutex_unlock(&pool_mu);
    if (w) { /* parked: it waits for a job, with no buffer in use */
        if (w->buf_size < need) {
            char *grown = realloc(w->buf, need);
            if (!grown) {
                park(w, 1); /* the pool may have refilled meanwhile: one more waits, for a while */
                return 0;
            }
            w->buf = grown;
            w->buf_size = need;
        }
        pthread_mutex_lock(&w->mu);
        w->job = s;
        if (w->sleeping) pthread_cond_signal(&w->cv);
        pthread_mutex_unlock(&w->mu);
        return 1;
    }
    w = calloc(1, sizeof(csv_worker));
    if (!w) return 0;
    w->buf = malloc(need);
    w->buf_size = need;
    w->job = s;
    pthread_attr_t attr;
    pthread_t thread;
    int ok = w->buf && pthread_attr_init(&attr) == 0;
    if (ok) {
        pthread_mutex_init(&w->mu, NULL);
        pthread_cond_init(&w->cv, NULL);
        pthread_attr_setdetachstate(&attr, PTHREAD_CREATE_DETACHED);
        ok = pthread_create(&thread, &attr, worker_main, w) == 0;
        pthread_attr_destroy(&attr);
        if (!ok) {
            pthread_mutex_destroy(&w->mu);
            pthread_cond_destroy(&w->cv);
        }
    }
    if (!ok) {
        free(w->buf);
        free(w);
    }
    return ok;
}

/* The table and what it holds, allocated as one block: the table, then the columns' pointers,
   strides and kinds, the file's name and the header (one allocation to make and free, not six). */
static void stream_free(csv_stream *s) { free(s); }

/* The table of file path (create: a new file, else an existing one), header and columns, also
   stored at *out (the caller's memory: a caller interrupted as this returns still has it);
   NULL when memory or a thread cannot be had.  desc: ncols, nrows, create, block_rows, then the
   columns' ncols pointers, ncols byte strides and ncols kinds (one array: one argument). */
void *dmeda_csv_stream_open(const intptr_t *desc, const char *path, const char *header, long header_len,
                            void **out) {
    *out = NULL;
    int ncols = (int)desc[0], create = (int)desc[2];
    long nrows = (long)desc[1], block_rows = (long)desc[3];
    size_t m = (size_t)(ncols > 0 ? ncols : 1); /* each part holds one entry at least */
    const char *const *cols = (const char *const *)(desc + 4);
    const intptr_t *strides = desc + 4 + m, *kinds = desc + 4 + 2 * m;
    size_t path_len = strlen(path), parts = 3 * m * sizeof(intptr_t);
    csv_stream *s = NULL;
    if (header_len < 0 ||
        posix_memalign((void **)&s, CACHE_LINE, sizeof(csv_stream) + parts + path_len + 1 + (size_t)header_len + 1) != 0)
        return NULL;
    memset(s, 0, sizeof(csv_stream));
    char *rest = (char *)s + sizeof(csv_stream); /* sizeof is a multiple of CACHE_LINE: aligned */
    s->cols = (const char **)rest;
    s->strides = (intptr_t *)(rest + m * sizeof(intptr_t));
    s->kinds = (intptr_t *)(rest + 2 * m * sizeof(intptr_t));
    s->path = rest + parts;
    s->header = s->path + path_len + 1;
    memcpy(s->path, path, path_len + 1);
    memcpy(s->header, header, (size_t)header_len);
    s->header[header_len] = 0;
    s->block_rows = block_rows > 0 ? block_rows : 1;
    for (int c = 0; c < ncols; c++) {
        s->cols[c] = cols[c];
        s->strides[c] = strides[c];
        s->kinds[c] = kinds[c];
    }
    s->header_len = header_len;
    s->create = create;
    s->ncols = ncols;
    s->fd = -1;
    s->renamed = -1;
    s->limit = nrows;
    s->pid = getpid();
    pthread_mutex_init(&s->mu, NULL);
    pthread_cond_init(&s->cv, NULL);
    if (!hand_over(s, (size_t)s->block_rows * ((size_t)MAX_CELL_BYTES * m + 1) + 64)) {
        pthread_mutex_destroy(&s->mu);
        pthread_cond_destroy(&s->cv);
        stream_free(s);
        return NULL;
    }
    *out = s;
    return s;
}

/* Rows 0 .. rows - 1 are final (the producer may have stored it already: see the words).
   Returns the error state (0: none). */
long dmeda_csv_stream_ready(void *h, long rows) {
    csv_stream *s = h;
    pthread_mutex_lock(&s->mu);
    if (rows > s->ready) STORE(s->ready, rows);
    if (s->writer_sleeps && block_due(s->ready, s->limit, s->taken, s->block_rows)) pthread_cond_signal(&s->cv);
    long err = s->err;
    pthread_mutex_unlock(&s->mu);
    return err;
}

/* The table ends after rows rows (all final).  If fewer than min_split of them are left, the
   writer takes them all and ends (and, given a target, kept by the caller until the table is
   freed, closes the file and renames it onto target, on its own thread: dmeda_csv_stream_stop
   (not now) waits for that, and the facts say how the rename went); returns rows.  Otherwise
   the writer goes on taking blocks from the front while the caller takes them from the back
   (dmeda_csv_stream_steal); returns -1. */
static long end_table(csv_stream *s, long rows, long min_split, const char *target) {
    pthread_mutex_lock(&s->mu);
    int all = rows - s->taken < min_split;
    if (rows > s->ready) STORE(s->ready, rows);
    if (rows < s->limit) STORE(s->limit, rows);
    if (all) {
        s->target = target;
        STORE(s->finish, 1);
    }
    if (s->writer_sleeps) pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
    return all ? rows : -1;
}

/* end_table with a target: the table is kept (the rename is the commit). */
long dmeda_csv_stream_commit(void *h, long rows, long min_split, const char *target) {
    return end_table(h, rows, min_split, target);
}

/* The last rows, at most n, of those the writer has not taken, for the caller to format: their
   first row (the writer takes none from there on), or -1 when the writer has taken all. */
long dmeda_csv_stream_steal(void *h, long n) {
    csv_stream *s = h;
    pthread_mutex_lock(&s->mu);
    long limit = s->limit, first = limit - n > s->taken ? limit - n : s->taken;
    if (first < limit) STORE(s->limit, first);
    pthread_mutex_unlock(&s->mu);
    return first < limit ? first : -1;
}

/* Take no new block (unless a split left it all and not now: then none beyond the limit) and
   wait until the writer has left the table.  Returns the rows it took. */
long dmeda_csv_stream_stop(void *h, int now) {
    csv_stream *s = h;
    if (s->pid != getpid()) return 0; /* a forked child: the writer is the parent's */
    pthread_mutex_lock(&s->mu);
    if (now) STORE(s->aborted, 1);
    if (now || !s->finish) STORE(s->stop, 1);
    if (s->writer_sleeps) pthread_cond_signal(&s->cv);
    pthread_mutex_unlock(&s->mu);
    long until = now_ns() + SPIN_DONE_NS;
    for (unsigned n = 1; !LOAD(s->done) && spin_round(n, until); n++) {
    }
    pthread_mutex_lock(&s->mu);
    while (!s->done) {
        s->closer_sleeps = 1;
        pthread_cond_wait(&s->cv, &s->mu);
        s->closer_sleeps = 0;
    }
    long taken = s->taken;
    pthread_mutex_unlock(&s->mu);
    return taken;
}

/* err, bad, bytes (the header's included), batches, writer CPU [ns], the file's descriptor (-1:
   not open, or closed by the commit), the commit's rename (-1: none; 0: done; an errno) (after
   the stop) into out[0..6]. */
void dmeda_csv_stream_facts(void *h, long *out) {
    csv_stream *s = h;
    pthread_mutex_lock(&s->mu);
    out[0] = s->err;
    out[1] = s->bad;
    out[2] = s->bytes;
    out[3] = s->batches;
    out[4] = s->cpu_ns;
    out[5] = s->fd;
    out[6] = s->renamed;
    pthread_mutex_unlock(&s->mu);
}

/* The end of the table after rows rows, not kept by the writer (end_table without a target);
   if that leaves the writer all that is left, also as dmeda_csv_stream_stop (not now) and
   dmeda_csv_stream_facts, the rows taken in out[7] (one call, where the caller has nothing to
   format).  Returns end_table's answer. */
long dmeda_csv_stream_close(void *h, long rows, long min_split, long *out) {
    long all = end_table(h, rows, min_split, NULL);
    if (all == rows) {
        out[7] = dmeda_csv_stream_stop(h, 0);
        dmeda_csv_stream_facts(h, out);
    }
    return all;
}

/* Stop (if not stopped) and release; the caller closes the file (its descriptor: out[5] of the
   facts).  In a forked child, nothing. */
void dmeda_csv_stream_free(void *h) {
    csv_stream *s = h;
    if (s->pid != getpid()) return;
    dmeda_csv_stream_stop(s, 1);
    pthread_mutex_destroy(&s->mu);
    pthread_cond_destroy(&s->cv);
    stream_free(s);
}
