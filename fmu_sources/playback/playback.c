/*
 * The playback unit in C, on the C units' FMI 2.0 front end (native/fmi2_cunit.c): recorded
 * signals played back from a CSV table (docs/calibration.md, Playback). The variables come
 * from the generated header playback_vars.h (fmu_sources/playback TABLE); the Python
 * reference is reference.py (PlaybackSlave, read_table): the same checks in the same order
 * with the same messages, the same numbers.
 *
 * The table: the file named by the String parameter `file` (empty: resources/table.csv, the
 * packaged one), read when initialization ends (the unit's object, made again from the
 * parameters after fmi2SetFMUstate), a regular file of at most PLAYBACK_MAX_BYTES bytes. CSV
 * as Python's csv module reads it (the excel dialect): fields separated by commas, a field
 * that starts with a double quote is quoted (commas, line ends and doubled quotes inside),
 * records end at \n, \r\n or \r (an empty line is an empty record), no field longer than
 * PLAYBACK_MAX_FIELD bytes. The first record names the columns (spaces around a name do not
 * count): `time` and `<signal>[1]` .. `<signal>[6]` (the first of each name), others are
 * ignored. Every later record is a data row (at most PLAYBACK_MAX_ROWS): its seven fields are
 * decimal numbers (an optional sign, digits with an optional point, an optional exponent,
 * spaces around), parsed with strtod in the "C" locale (correctly rounded, as Python's
 * float()), finite, and the times strictly increase. A problem is one message naming the file
 * and the line (`playback: FILE:LINE: ...`); so a huge or hostile file costs at most a bounded
 * read (no pipe or device is read: they are not regular files) and bounded memory.
 *
 * Outputs tau_m_ref[1..6] at each communication point t: held from the last sample at or
 * before t (interpolation = hold, to 1e-12 s) or as numpy.interp (linear); a t more than
 * 1e-12 s outside the table's times is an error naming both.
 */
#define _GNU_SOURCE /* statx, strtod_l */
#include <errno.h>
#include <fcntl.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "fmi2_cunit.h"
#include "playback_vars.h"

#define N_SIGNALS 6
#define N_COLUMNS (1 + N_SIGNALS) /* time, then the signals */
#define PLAYBACK_MAX_BYTES (1L << 30)
#define PLAYBACK_MAX_ROWS (1L << 22)
#define PLAYBACK_MAX_FIELD 131072L /* bytes; Python's csv.field_size_limit() */
#define TIME_TOLERANCE 1e-12       /* s */
#define READ_CHUNK 65536

CUNIT_CHECK_KINDS();
_Static_assert(VR_tau_m_ref_6 == VR_tau_m_ref_1 + 5, "tau_m_ref has consecutive references");

static const char DEFAULT_TABLE[] = "table.csv"; /* in resources/ */

/* The unit's object: the table read from the parameters `file` and `signal`. */
typedef struct {
    char file[CUNIT_STRING_CAPACITY], signal[CUNIT_STRING_CAPACITY]; /* what it was read for */
    size_t n;                                                        /* rows */
    double *t; /* [n] s, strictly increasing */
    double *v; /* [n][N_SIGNALS] */
} Table;

/* ------------------------------------------------------------------ the reader -- */

enum { START_RECORD, START_FIELD, IN_FIELD, IN_QUOTED, QUOTE_IN_QUOTED };
enum { FIELD_ABSENT, FIELD_NUMBER, FIELD_NOT_NUMBER, FIELD_NOT_FINITE };

typedef struct {
    CUnitInstance *c;
    const char *fn; /* the FMI call that reads, for messages; NULL: not logged (the
                             * outputs in Initialization Mode) */
    const char *path;
    locale_t c_locale;
    char names[N_COLUMNS][CUNIT_STRING_CAPACITY + 8];
    long column[N_COLUMNS]; /* the header's column of each name, -1 until found */
    int header_done;
    /* the current record */
    int state, after_cr;
    long line, fields;
    char *field; /* [PLAYBACK_MAX_FIELD + 1] */
    long field_len;
    int status[N_COLUMNS]; /* FIELD_* of each name's field */
    double value[N_COLUMNS];
    /* the rows */
    size_t rows, capacity;
    double *t, *v;
    long bad_time_line; /* the first row whose time does not increase, 0: none */
} Reader;

static int fail_at(Reader *r, long line, const char *fmt, ...) FMI2_PRINTF(3, 4);

/* Log "FN: playback: FILE:LINE: " and the text (line 0: "FN: playback: FILE: "); returns 0. */
static int fail_at(Reader *r, long line, const char *fmt, ...)
{
    char text[2048], where[32] = "";
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    if (line > 0) snprintf(where, sizeof where, ":%ld", line);
    if (r->fn) LOG_ERROR(r->c, "%s: playback: %s%s: %s", r->fn, r->path, where, text);
    return 0;
}

#define fail(r, ...) fail_at((r), 0, __VA_ARGS__)

static int is_space(char ch)
{
    return ch == ' ' || ch == '\t' || ch == '\n' || ch == '\r' || ch == '\v' || ch == '\f';
}

/* A decimal number as the grammar of the top of the file says (no hex, no words): 1, else 0. */
static int is_decimal(const char *s, long n)
{
    long i = 0, digits = 0;
    while (i < n && is_space(s[i])) i++;
    if (i < n && (s[i] == '+' || s[i] == '-')) i++;
    while (i < n && s[i] >= '0' && s[i] <= '9') i++, digits++;
    if (i < n && s[i] == '.') {
        i++;
        while (i < n && s[i] >= '0' && s[i] <= '9') i++, digits++;
    }
    if (digits == 0) return 0;
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        i++;
        if (i < n && (s[i] == '+' || s[i] == '-')) i++;
        long exponent_digits = 0;
        while (i < n && s[i] >= '0' && s[i] <= '9') i++, exponent_digits++;
        if (exponent_digits == 0) return 0;
    }
    while (i < n && is_space(s[i])) i++;
    return i == n;
}

/* inf, infinity or nan (any case, a sign, spaces around): what Python's float() reads as a
 * non-finite number. */
static int is_non_finite_word(const char *s, long n)
{
    long i = 0, j = n;
    while (i < j && is_space(s[i])) i++;
    while (j > i && is_space(s[j - 1])) j--;
    if (i < j && (s[i] == '+' || s[i] == '-')) i++;
    static const char *const words[] = {"inf", "infinity", "nan"};
    for (int w = 0; w < 3; w++)
        if ((long)strlen(words[w]) == j - i && strncasecmp(s + i, words[w], (size_t)(j - i)) == 0)
            return 1;
    return 0;
}

/* The field just ended, the record's field number r->fields. */
static int end_field(Reader *r)
{
    const long index = r->fields++;
    if (!r->header_done) { /* a column name, spaces around it stripped */
        long i = 0, j = r->field_len;
        while (i < j && is_space(r->field[i])) i++;
        while (j > i && is_space(r->field[j - 1])) j--;
        for (int k = 0; k < N_COLUMNS; k++)
            if (r->column[k] < 0 && (long)strlen(r->names[k]) == j - i &&
                memcmp(r->names[k], r->field + i, (size_t)(j - i)) == 0)
                r->column[k] = index;
        return 1;
    }
    for (int k = 0; k < N_COLUMNS; k++) {
        if (r->column[k] != index) continue;
        if (is_decimal(r->field, r->field_len)) {
            r->field[r->field_len] = '\0';
            r->value[k] = strtod_l(r->field, NULL, r->c_locale);
            r->status[k] = isfinite(r->value[k]) ? FIELD_NUMBER : FIELD_NOT_FINITE;
        } else {
            r->status[k] =
                is_non_finite_word(r->field, r->field_len) ? FIELD_NOT_FINITE : FIELD_NOT_NUMBER;
        }
    }
    return 1;
}

/* Room for one more row; 0 (logged) at the row cap or out of memory. */
static int grow(Reader *r)
{
    if (r->rows == (size_t)PLAYBACK_MAX_ROWS)
        return fail(r, "more than %ld data rows", PLAYBACK_MAX_ROWS);
    if (r->rows < r->capacity) return 1;
    const size_t capacity = r->capacity ? 2 * r->capacity : 1024;
    double *t = realloc(r->t, capacity * sizeof *t);
    if (t) r->t = t;
    double *v = t ? realloc(r->v, capacity * N_SIGNALS * sizeof *v) : NULL;
    if (v) r->v = v;
    if (!t || !v) return fail(r, "out of memory for %zu rows", capacity);
    r->capacity = capacity;
    return 1;
}

/* The record just ended (its line r->line): the header, or a data row checked and kept. */
static int end_record(Reader *r)
{
    const long line = r->line;
    if (!r->header_done) {
        char missing[2048] = "";
        for (int k = 0; k < N_COLUMNS; k++)
            if (r->column[k] < 0)
                snprintf(missing + strlen(missing), sizeof missing - strlen(missing), "%s%s",
                         missing[0] ? ", " : "", r->names[k]);
        if (missing[0]) return fail_at(r, line, "missing column(s) %s", missing);
        r->header_done = 1;
        return 1;
    }
    if (!grow(r)) return 0;
    for (int k = 0; k < N_COLUMNS; k++) { /* in the names' order, as the reference */
        if (r->status[k] == FIELD_ABSENT)
            return fail_at(r, line, "no %s (the row has %ld fields)", r->names[k], r->fields);
        if (r->status[k] == FIELD_NOT_NUMBER)
            return fail_at(r, line, "%s is not a number", r->names[k]);
    }
    for (int k = 0; k < N_COLUMNS; k++)
        if (r->status[k] == FIELD_NOT_FINITE)
            return fail_at(r, line, "%s is not finite", r->names[k]);
    if (r->rows > 0 && !(r->value[0] > r->t[r->rows - 1]) && !r->bad_time_line)
        r->bad_time_line = line;
    r->t[r->rows] = r->value[0];
    memcpy(r->v + r->rows * N_SIGNALS, r->value + 1, N_SIGNALS * sizeof(double));
    r->rows++;
    return 1;
}

static void start_record(Reader *r)
{
    r->fields = 0;
    for (int k = 0; k < N_COLUMNS; k++) r->status[k] = FIELD_ABSENT;
}

static int add_char(Reader *r, char ch)
{
    if (r->field_len >= PLAYBACK_MAX_FIELD)
        return fail_at(r, r->line, "a field longer than %ld characters", PLAYBACK_MAX_FIELD);
    r->field[r->field_len++] = ch;
    return 1;
}

/* A byte outside quotes in a field (or after its closing quote): a comma ends the field, a
 * line end the record, any other byte is the field's (IN_FIELD); 0 when the reading stops. */
static int unquoted(Reader *r, char ch)
{
    int ok;
    if (ch == ',') {
        ok = end_field(r);
        r->state = START_FIELD;
    } else if (ch == '\n' || ch == '\r') {
        ok = end_field(r) && end_record(r);
        r->state = START_RECORD;
    } else {
        ok = add_char(r, ch);
        r->state = IN_FIELD;
    }
    return ok;
}

/* One byte of the file through the csv state machine (Python's _csv.c, excel dialect, not
 * strict); 0 when the reading stops (logged). */
static int feed(Reader *r, char ch)
{
    const int line_end = ch == '\r' || (ch == '\n' && !r->after_cr);
    if (ch == '\n' && r->after_cr) { /* \r\n: one line end, already taken at the \r */
        r->after_cr = 0;
        if (r->state != IN_QUOTED) return 1;
        return add_char(r, ch);
    }
    r->after_cr = ch == '\r';
    int ok = 1;
    switch (r->state) {
    case START_RECORD:
        start_record(r);
        if (ch == '\n' || ch == '\r') { /* an empty line: an empty record */
            ok = end_record(r);
            break;
        }
        r->state = START_FIELD;
        /* fall through */
    case START_FIELD:
        r->field_len = 0;
        if (ch == '"')
            r->state = IN_QUOTED;
        else
            ok = unquoted(r, ch);
        break;
    case IN_FIELD:
        ok = unquoted(r, ch);
        break;
    case IN_QUOTED:
        if (ch == '"')
            r->state = QUOTE_IN_QUOTED;
        else
            ok = add_char(r, ch);
        break;
    case QUOTE_IN_QUOTED:
        if (ch == '"') {
            ok = add_char(r, ch);
            r->state = IN_QUOTED;
        } else {
            ok = unquoted(r, ch);
        }
        break;
    }
    if (line_end) r->line++;
    return ok;
}

/* 1 if the file at fd is a regular file of at most PLAYBACK_MAX_BYTES bytes (as far as statx
 * tells; a kernel without it: the read is bounded anyway), else 0 logged. */
static int check_file(Reader *r, int fd)
{
    struct statx st;
    if (statx(fd, "", AT_EMPTY_PATH, STATX_TYPE | STATX_SIZE, &st) != 0) return 1;
    if ((st.stx_mask & STATX_TYPE) && !S_ISREG(st.stx_mode)) return fail(r, "not a regular file");
    if ((st.stx_mask & STATX_SIZE) && st.stx_size > (unsigned long long)PLAYBACK_MAX_BYTES)
        return fail(r, "larger than %ld bytes", PLAYBACK_MAX_BYTES);
    return 1;
}

/* Read the table of `path` for the columns time and signal[1..6] into *table (1), or log the
 * first problem as a message of `fn` (NULL: not logged) (0). */
static int read_table(CUnitInstance *c, const char *fn, const char *path, const char *signal,
                      Table *table)
{
    Reader r = {.c = c, .fn = fn, .path = path, .line = 1, .state = START_RECORD};
    snprintf(r.names[0], sizeof r.names[0], "time");
    for (int k = 1; k < N_COLUMNS; k++)
        snprintf(r.names[k], sizeof r.names[k], "%s[%d]", signal, k);
    for (int k = 0; k < N_COLUMNS; k++) r.column[k] = -1;
    const int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return fail(&r, "%s", strerror(errno));
    char *chunk = malloc(READ_CHUNK);
    r.field = malloc(PLAYBACK_MAX_FIELD + 1);
    r.c_locale = newlocale(LC_NUMERIC_MASK, "C", (locale_t)0);
    long total = 0;
    int ok = chunk && r.field && r.c_locale ? check_file(&r, fd) : fail(&r, "out of memory");
    while (ok) {
        const ssize_t got = read(fd, chunk, READ_CHUNK);
        if (got < 0 && errno == EINTR) continue;
        if (got < 0) {
            ok = fail(&r, "%s", strerror(errno));
            break;
        }
        if (got == 0) break;
        total += got;
        if (total > PLAYBACK_MAX_BYTES) {
            ok = fail(&r, "larger than %ld bytes", PLAYBACK_MAX_BYTES);
            break;
        }
        for (ssize_t i = 0; ok && i < got; i++) ok = feed(&r, chunk[i]);
    }
    if (ok && r.state != START_RECORD) ok = end_field(&r) && end_record(&r); /* no line end */
    close(fd);
    if (ok && !r.header_done) ok = fail(&r, "empty file");
    if (ok && r.rows == 0) ok = fail(&r, "no data rows");
    if (ok && r.bad_time_line) ok = fail_at(&r, r.bad_time_line, "time does not increase");
    free(chunk);
    free(r.field);
    if (r.c_locale) freelocale(r.c_locale);
    if (!ok) {
        free(r.t);
        free(r.v);
        return 0;
    }
    table->n = r.rows;
    table->t = r.t;
    table->v = r.v;
    return 1;
}

/* ------------------------------------------------------------------- the table -- */

/* The path of the table to read: `file`, or the packaged one in the resources folder; 0 when
 * there is none (logged as a message of `fn`, unless NULL). */
static int table_path(CUnitInstance *c, const char *fn, char *path, size_t size)
{
    const char *file = cunit_string(c, VR_file);
    if (file[0]) return snprintf(path, size, "%s", file) < (int)size;
    if (!c->resources[0]) {
        if (fn)
            LOG_ERROR(c,
                      "%s: file is empty, so the packaged table is played back, but the "
                      "host gave no resources folder (fmuResourceLocation)",
                      fn);
        return 0;
    }
    if (snprintf(path, size, "%s/%s", c->resources, DEFAULT_TABLE) >= (int)size) {
        if (fn) LOG_ERROR(c, "%s: the resources folder's path is too long", fn);
        return 0;
    }
    return 1;
}

static void free_table(Table *table)
{
    if (!table) return;
    free(table->t);
    free(table->v);
    free(table);
}

/* The table of the parameters as they are, read into a new object (NULL: logged as a message
 * of `fn`, unless NULL). */
static Table *load_table(CUnitInstance *c, const char *fn)
{
    char path[CUNIT_STRING_CAPACITY + 4096];
    Table *table = calloc(1, sizeof *table);
    if (!table) {
        if (fn) LOG_ERROR(c, "%s: out of memory", fn);
        return NULL;
    }
    snprintf(table->file, sizeof table->file, "%s", cunit_string(c, VR_file));
    snprintf(table->signal, sizeof table->signal, "%s", cunit_string(c, VR_signal));
    if (!table_path(c, fn, path, sizeof path) || !read_table(c, fn, path, table->signal, table)) {
        free_table(table);
        return NULL;
    }
    return table;
}

/* The row index of the last sample at or before t (to TIME_TOLERANCE), at least 0. */
static size_t held_row(const Table *table, double t)
{
    const double key = t + TIME_TOLERANCE;
    size_t lo = 0, hi = table->n; /* numpy.searchsorted(t, key, side="right"): first > key */
    while (lo < hi) {
        const size_t mid = lo + (hi - lo) / 2;
        if (table->t[mid] <= key)
            lo = mid + 1;
        else
            hi = mid;
    }
    return lo > 0 ? lo - 1 : 0;
}

/* numpy.interp(x, t, column) of signal j, operation by operation (numpy's arr_interp). */
static double interpolate(const Table *table, size_t j, double x)
{
    const double *xp = table->t;
    const size_t n = table->n;
#define FP(k) (table->v[(k) * N_SIGNALS + j])
    if (n == 1 || x <= xp[0]) return FP(0); /* before: the left value; at xp[0]: fp[0] */
    if (x >= xp[n - 1]) return FP(n - 1);   /* after: the right value; at the end: fp[-1] */
    size_t lo = 0, hi = n - 1;              /* xp[lo] <= x < xp[hi] */
    while (hi - lo > 1) {
        const size_t mid = lo + (hi - lo) / 2;
        if (xp[mid] <= x)
            lo = mid;
        else
            hi = mid;
    }
    if (xp[lo] == x) return FP(lo); /* on a sample: its value (numpy: no 0 * inf) */
    /* numpy retries a NaN from the other end: with finite values and strictly increasing
     * times, a NaN needs x on a sample, which returned above */
    const double slope = (FP(lo + 1) - FP(lo)) / (xp[lo + 1] - xp[lo]);
    return slope * (x - xp[lo]) + FP(lo);
#undef FP
}

/* 1 if t is inside the table's times (to TIME_TOLERANCE); else 0, logged naming `fn`
 * (NULL: not logged). */
static int inside(CUnitInstance *c, const char *fn, double t)
{
    const Table *table = c->object;
    const double first = table->t[0], last = table->t[table->n - 1];
    if (t >= first - TIME_TOLERANCE && t <= last + TIME_TOLERANCE) return 1;
    if (fn)
        LOG_ERROR(c, "%s: t = %.9g s is outside the table's %.9g .. %.9g s", fn, t, first, last);
    return 0;
}

/* tau_m_ref at t; 0 (logged, naming `fn`) when t is outside the table's times. */
static int publish(CUnitInstance *c, const char *fn, double t)
{
    const Table *table = c->object;
    if (!inside(c, fn, t)) return 0;
    double *out = c->reals + VR_tau_m_ref_1;
    if (c->integers[VR_interpolation] == INTERPOLATION_LINEAR) {
        for (size_t j = 0; j < N_SIGNALS; j++) out[j] = interpolate(table, j, t);
    } else {
        const double *row = table->v + held_row(table, t) * N_SIGNALS;
        for (size_t j = 0; j < N_SIGNALS; j++) out[j] = row[j];
    }
    return 1;
}

/* ------------------------------------------------------- the unit's callbacks -- */

static int load_parameters(CUnitInstance *c)
{
    (void)c; /* the file is read by create, the interpolation kept to its items on set */
    return 1;
}

/* The unit's object: the table (after load_parameters, and again after fmi2SetFMUstate),
 * and the start time inside it. */
static int create(CUnitInstance *c)
{
    const int restored = (c->core->progress.state & (ST_STEP_COMPLETE | ST_STEP_FAILED)) != 0;
    c->object = load_table(c, restored ? "fmi2SetFMUstate" : "fmi2ExitInitializationMode");
    if (!c->object) return 0;
    return restored || inside(c, "fmi2ExitInitializationMode", c->core->progress.time);
}

static void destroy(CUnitInstance *c) { free_table(c->object); }

static void initialize(CUnitInstance *c)
{
    const Table *table = c->object;
    publish(c, "fmi2ExitInitializationMode", c->core->progress.time); /* inside: create */
    fmi2_log(c, fmi2OK, "logEvents",
             "fmi2ExitInitializationMode: %zu rows of %s[1..6], "
             "%.9g .. %.9g s, %s",
             table->n, table->signal, table->t[0], table->t[table->n - 1],
             INTERPOLATION_ITEMS[c->integers[VR_interpolation]]);
}

/* fmi2GetReal in Initialization Mode: the outputs at the start time from the table of the
 * parameters as they are (read once for them). A table that cannot be read, or a start time
 * outside it, leaves them as they are (0), quietly: the exit of initialization reports it. */
static void initial_outputs(CUnitInstance *c)
{
    const Table *table = c->object;
    if (!table || strcmp(table->file, cunit_string(c, VR_file)) != 0 ||
        strcmp(table->signal, cunit_string(c, VR_signal)) != 0) {
        if (c->object) destroy(c);
        c->object = load_table(c, NULL);
    }
    if (c->object && inside(c, NULL, c->core->progress.time))
        publish(c, NULL, c->core->progress.time);
}

static fmi2Status do_step(CUnitInstance *c, double t, double h)
{
    return publish(c, "fmi2DoStep", t + h) ? fmi2OK : fmi2Error;
}

const CUnit CUNIT = {
    .vars = PLAYBACK_CUNIT_VARIABLES,
    .data_size = 0,
    .string_values = "a path, or a column name",
    CUNIT_CALLBACKS,
    .create = create,
    .destroy = destroy,
};
