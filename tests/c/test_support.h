/*
 * What the C test programs share: CHECK / EXPECT (count failures, keep going) and reading a
 * whole file. Header-only (static inline), C11 and C++17.
 */
#ifndef DFINENET_TEST_SUPPORT_H
#define DFINENET_TEST_SUPPORT_H

#include <stdio.h>
#include <stdlib.h>

#ifdef __cplusplus
#define STATIC_ASSERT static_assert
#else
#define STATIC_ASSERT _Static_assert
#endif

/* Failed checks so far (one definition per program: each test program is one TU). */
static int failures = 0;
#define CHECK(cond)                                                                  \
    do {                                                                             \
        if (!(cond)) {                                                               \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
            failures++;                                                              \
        }                                                                            \
    } while (0)
#define EXPECT(call, status) CHECK((call) == (status))

/* The whole file at `path` (malloc'd; the caller frees it); its size in *len (may be NULL).
 * Exits with status 2 when the file cannot be read. */
static inline void *read_file(const char *path, size_t *len) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "cannot open %s\n", path);
        exit(2);
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *buf = malloc((size_t)n);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) {
        fprintf(stderr, "cannot read %s\n", path);
        exit(2);
    }
    fclose(f);
    if (len) *len = (size_t)n;
    return buf;
}

#endif
