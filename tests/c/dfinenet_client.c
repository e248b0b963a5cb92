/*
 * A camera-driver-style C client of dfinenet-service, through dfn_client_* only. Compiled
 * with -Wall -Wextra -Wpedantic -Werror by service/tests/c_client.rs, which starts the
 * service, runs this program and compares what it writes with the in-process engine.
 *
 * usage: dfinenet_client SERVICE W H SCALE FX FY CX CY RGB0 DEPTH0 RGB1 DEPTH1 N OUT
 * Publishes frames 0..N-1 (reference frame k % 2, stamped 1 s + k * 33 333 us), waits for each
 * result and writes, per frame: depth (floats at model resolution), then the result header.
 * OUT "-" writes nothing (the kill -9 test). Prints "frame K status S e2e_us E" per frame.
 * Every function's NULL / out-of-order / unavailable paths are checked first; at the end a
 * late dfn_observer must get the last result at once (history).
 */
/* nanosleep: POSIX, hidden by -std=c11 without this. */
#define _POSIX_C_SOURCE 199309L

#include "dfinenet.h"
#include "test_support.h"

#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

/* The shared-memory layout; the Rust side asserts the same (transport/src/protocol.rs). */
STATIC_ASSERT(sizeof(dfn_shm_frame_header) == 128, "frame header layout");
STATIC_ASSERT(offsetof(dfn_shm_frame_header, width) == 40, "frame header layout");
STATIC_ASSERT(offsetof(dfn_shm_frame_header, depth_format) == 80, "frame header layout");
STATIC_ASSERT(offsetof(dfn_shm_frame_header, fx_px) == 88, "frame header layout");
STATIC_ASSERT(sizeof(dfn_shm_result_header) == 792, "result header layout");
STATIC_ASSERT(offsetof(dfn_shm_result_header, result) == 64, "result header layout");
STATIC_ASSERT(offsetof(dfn_shm_result_header, error) == 536, "result header layout");
STATIC_ASSERT(sizeof(dfn_frame_result) == 472, "dfn_frame_result layout");
STATIC_ASSERT(sizeof(dfn_timings) == 24, "dfn_timings layout");
/* The client's own structs (ffi/src/client.rs). */
STATIC_ASSERT(sizeof(dfn_client_config) == 32, "dfn_client_config layout");
STATIC_ASSERT(sizeof(dfn_frame_slot) == 64, "dfn_frame_slot layout");
STATIC_ASSERT(sizeof(dfn_client_frame_info) == 48, "dfn_client_frame_info layout");
STATIC_ASSERT(sizeof(dfn_client_result) == 32, "dfn_client_result layout");
STATIC_ASSERT(DFN_SHM_ERROR_LEN == 256, "error text length");

static void sleep_ms(long ms) {
    struct timespec ts = {ms / 1000, (ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* Bad input on purpose, before the real work: each call answers with its status. */
static void check_bad_input(const dfn_client_config *good) {
    char err[DFN_ERROR_MAX_LEN];
    dfn_client *client = NULL;
    dfn_client_config cfg = *good;
    dfn_frame_slot slot;
    dfn_client_frame_info info;
    dfn_client_result result;
    uint64_t seq = 0;
    size_t len = 0;

    EXPECT(dfn_client_config_init(NULL), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_new(NULL, &client, err, sizeof err), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_new(&cfg, NULL, err, sizeof err), DFN_STATUS_NULL_ARGUMENT);
    cfg.struct_size = 7;
    EXPECT(dfn_client_new(&cfg, &client, err, sizeof err), DFN_STATUS_ABI_MISMATCH);
    cfg = *good;
    cfg.depth_format = 99;
    EXPECT(dfn_client_new(&cfg, &client, err, sizeof err), DFN_STATUS_INVALID_ARGUMENT);
    cfg = *good;
    cfg.width = 0;
    EXPECT(dfn_client_new(&cfg, &client, err, sizeof err), DFN_STATUS_INVALID_ARGUMENT);
    cfg = *good;
    cfg.service_name = "dfinenet-test/nobody-serves-this";
    EXPECT(dfn_client_new(&cfg, &client, err, sizeof err), DFN_STATUS_SERVICE_UNAVAILABLE);
    CHECK(strlen(err) > 0);
    CHECK(client == NULL);

    EXPECT(dfn_client_loan_frame(NULL, &slot), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_publish(NULL, &info, &seq), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_wait_result(NULL, 1, 0, &result), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_release_result(NULL), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_client_last_error(NULL, err, sizeof err, &len), DFN_STATUS_NULL_ARGUMENT);
    dfn_client_free(NULL);
}

static dfn_client *connect_with_retry(const dfn_client_config *cfg) {
    char err[DFN_ERROR_MAX_LEN];
    for (int attempt = 0; attempt < 200; attempt++) {
        dfn_client *client = NULL;
        dfn_status s = dfn_client_new(cfg, &client, err, sizeof err);
        if (s == DFN_STATUS_OK) return client;
        if (s != DFN_STATUS_SERVICE_UNAVAILABLE) {
            fprintf(stderr, "dfn_client_new: %s: %s\n", dfn_status_str(s), err);
            exit(1);
        }
        sleep_ms(50);
    }
    fprintf(stderr, "no service after 10 s: %s\n", err);
    exit(1);
}

int main(int argc, char **argv) {
    if (argc != 15) {
        fprintf(stderr, "usage: %s SERVICE W H SCALE FX FY CX CY RGB0 DEPTH0 RGB1 DEPTH1 N OUT\n", argv[0]);
        return 2;
    }
    dfn_client_config cfg;
    EXPECT(dfn_client_config_init(&cfg), DFN_STATUS_OK);
    cfg.service_name = argv[1];
    cfg.width = (uint32_t)atoi(argv[2]);
    cfg.height = (uint32_t)atoi(argv[3]);
    cfg.depth_format = DFN_DEPTH_U16;
    float scale = (float)atof(argv[4]);
    double fx = atof(argv[5]), fy = atof(argv[6]), cx = atof(argv[7]), cy = atof(argv[8]);
    size_t rgb_len[2], depth_len[2];
    const unsigned char *rgb[2] = {(const unsigned char *)read_file(argv[9], &rgb_len[0]),
                                   (const unsigned char *)read_file(argv[11], &rgb_len[1])};
    const uint16_t *depth[2] = {(const uint16_t *)read_file(argv[10], &depth_len[0]),
                                (const uint16_t *)read_file(argv[12], &depth_len[1])};
    int n = atoi(argv[13]);
    FILE *out = strcmp(argv[14], "-") == 0 ? NULL : fopen(argv[14], "wb");

    check_bad_input(&cfg);
    dfn_client *client = connect_with_retry(&cfg);

    /* Out of order: publish and release before anything was loaned or received. */
    dfn_client_frame_info info;
    memset(&info, 0, sizeof info);
    uint64_t seq = 0;
    EXPECT(dfn_client_publish(client, &info, &seq), DFN_STATUS_CALL_ORDER);
    EXPECT(dfn_client_release_result(client), DFN_STATUS_CALL_ORDER);
    EXPECT(dfn_client_publish(client, NULL, &seq), DFN_STATUS_NULL_ARGUMENT);
    char err[DFN_ERROR_MAX_LEN];
    size_t err_len = 0;
    EXPECT(dfn_client_last_error(client, err, sizeof err, &err_len), DFN_STATUS_OK);
    CHECK(err_len > 0);

    for (int k = 0; k < n; k++) {
        dfn_frame_slot slot;
        EXPECT(dfn_client_loan_frame(client, &slot), DFN_STATUS_OK);
        if (k == 0) {
            dfn_frame_slot second;
            EXPECT(dfn_client_loan_frame(client, &second), DFN_STATUS_CALL_ORDER);
        }
        CHECK(slot.rgb_len == rgb_len[k % 2] && slot.depth_len * sizeof(uint16_t) == depth_len[k % 2]);
        CHECK(slot.depth_format == DFN_DEPTH_U16 && ((uintptr_t)slot.depth % sizeof(uint16_t)) == 0);
        /* The camera writes in place: here, one memcpy per plane (rows are packed). */
        memcpy(slot.rgb, rgb[k % 2], slot.rgb_len);
        memcpy(slot.depth, depth[k % 2], slot.depth_len * sizeof(uint16_t));

        info.timestamp_us = 1000000u + 33333u * (uint64_t)k;
        info.fx_px = fx;
        info.fy_px = fy;
        info.cx_px = cx;
        info.cy_px = cy;
        info.depth_scale = scale;
        EXPECT(dfn_client_publish(client, &info, &seq), DFN_STATUS_OK);

        dfn_client_result result;
        dfn_status s = dfn_client_wait_result(client, seq, 5000000u, &result);
        if (s != DFN_STATUS_OK) {
            fprintf(stderr, "frame %d: dfn_client_wait_result: %s\n", k, dfn_status_str(s));
            failures++;
            break;
        }
        const dfn_shm_result_header *h = result.header;
        CHECK(h->frame_seq == seq);
        CHECK(result.depth_len == (size_t)h->depth_width * h->depth_height);
        printf("frame %d status %d e2e_us %llu\n", k, (int)h->status, (unsigned long long)result.end_to_end_us);
        fflush(stdout);
        if (h->status != DFN_STATUS_OK) {
            fprintf(stderr, "frame %d refused: %s\n", k, (const char *)h->error);
            failures++;
        }
        if (out) {
            fwrite(result.depth, sizeof(float), result.depth_len, out);
            fwrite(h, sizeof *h, 1, out);
        }
        EXPECT(dfn_client_release_result(client), DFN_STATUS_OK);
    }
    /* A planner joining late: it gets the last result at once (history 1), then releases it. */
    dfn_observer *observer = NULL;
    EXPECT(dfn_observer_new(NULL, &observer, err, sizeof err), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_observer_new(cfg.service_name, NULL, err, sizeof err), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_observer_new("dfinenet-test/nobody-serves-this", &observer, err, sizeof err),
           DFN_STATUS_SERVICE_UNAVAILABLE);
    EXPECT(dfn_observer_new(cfg.service_name, &observer, err, sizeof err), DFN_STATUS_OK);
    if (observer && n > 0 && failures == 0) {
        dfn_client_result seen;
        EXPECT(dfn_observer_release_result(observer), DFN_STATUS_CALL_ORDER);
        EXPECT(dfn_observer_wait_next(observer, 1000000u, NULL), DFN_STATUS_NULL_ARGUMENT);
        EXPECT(dfn_observer_wait_next(observer, 1000000u, &seen), DFN_STATUS_OK);
        CHECK(seen.header->frame_seq == seq && seen.header->status == DFN_STATUS_OK);
        EXPECT(dfn_observer_release_result(observer), DFN_STATUS_OK);
    }
    dfn_observer_free(observer);
    dfn_observer_free(NULL);
    dfn_client_free(client);
    if (out) fclose(out);
    for (int i = 0; i < 2; i++) {
        free((void *)rgb[i]);
        free((void *)depth[i]);
    }
    if (failures) {
        fprintf(stderr, "%d check(s) failed\n", failures);
        return 1;
    }
    return 0;
}
