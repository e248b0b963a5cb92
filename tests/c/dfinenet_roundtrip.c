/*
 * A flight-stack-style C consumer of libdfinenet. Compiled as C11 and as C++17 with
 * -Wall -Wextra -Wpedantic -Werror by tests/tests/c_api.rs, which then compares what it
 * writes with the Rust API's results for the same frames.
 *
 * usage: dfinenet_roundtrip DEPTH.onnx POSE.onnx W H SCALE RGB0 DEPTH0 RGB1 DEPTH1 OUT
 * OUT receives, per frame: the model-resolution depth (floats), then the dfn_frame_result.
 * Every function's NULL / invalid / too-small paths are checked on the way.
 */
#include "dfinenet.h"
#include "test_support.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>


/* Layout the Rust side asserts too (ffi/src/types.rs, abi/src/result.rs). */
STATIC_ASSERT(sizeof(dfn_config) == 80, "dfn_config layout");
STATIC_ASSERT(sizeof(dfn_memory_stats) == 48, "dfn_memory_stats layout");
STATIC_ASSERT(sizeof(dfn_frame) == 104, "dfn_frame layout");
STATIC_ASSERT(sizeof(dfn_depth_out) == 32, "dfn_depth_out layout");
STATIC_ASSERT(sizeof(dfn_pose) == 184, "dfn_pose layout");
STATIC_ASSERT(sizeof(dfn_frame_result) == 472, "dfn_frame_result layout");
STATIC_ASSERT(DFN_VERSION_NUMBER == DFN_VERSION_MAJOR * 10000 + DFN_VERSION_MINOR * 100 + DFN_VERSION_PATCH,
              "composite version macro");



static void check_bad_arguments(dfn_engine *engine, const dfn_frame *good, float *depth, size_t n) {
    dfn_frame_result result;
    dfn_depth_out out;
    memset(&out, 0, sizeof out);
    out.model_res = depth;
    out.model_res_len = n;
    /* every pointer argument, one at a time */
    EXPECT(dfn_engine_process(NULL, good, &out, &result), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_process(engine, NULL, &out, &result), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_process(engine, good, NULL, &result), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_process(engine, good, &out, NULL), DFN_STATUS_NULL_ARGUMENT);
    dfn_frame bad = *good;
    bad.rgb = NULL;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_NULL_ARGUMENT);
    bad = *good;
    bad.depth = NULL;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_NULL_ARGUMENT);
    dfn_depth_out no_model = out;
    no_model.model_res = NULL;
    EXPECT(dfn_engine_process(engine, good, &no_model, &result), DFN_STATUS_NULL_ARGUMENT);
    /* invalid values */
    bad = *good;
    bad.depth_format = 7;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_INVALID_ARGUMENT);
    bad = *good;
    bad.depth = (const char *)good->depth + 1; /* misaligned uint16_t samples */
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_INVALID_ARGUMENT);
    bad = *good;
    bad.width = 0;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_FRAME_SIZE);
    bad = *good;
    bad.rgb_stride_bytes = 3;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_FRAME_STRIDE);
    bad = *good;
    bad.rgb_len -= 1;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_FRAME_BUFFER);
    /* strides whose stride * (height - 1) + row wraps around size_t: too small a buffer */
    const size_t wrapping[3] = {SIZE_MAX, SIZE_MAX / (good->height - 1) + 1, SIZE_MAX / 2 + 1};
    for (int i = 0; i < 3; i++) {
        bad = *good;
        bad.rgb_stride_bytes = wrapping[i];
        EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_FRAME_BUFFER);
        bad = *good;
        bad.depth_stride_px = wrapping[i];
        EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_FRAME_BUFFER);
    }
    bad = *good;
    bad.depth_scale = -1.0f;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_DEPTH_SCALE);
    bad = *good;
    bad.fx_px = 0.0;
    EXPECT(dfn_engine_process(engine, &bad, &out, &result), DFN_STATUS_INTRINSICS);
    dfn_depth_out short_out = out;
    short_out.model_res_len = n - 1;
    EXPECT(dfn_engine_process(engine, good, &short_out, &result), DFN_STATUS_OUTPUT_SIZE);
    /* the reason is readable; a too-small buffer is refused */
    char msg[DFN_ERROR_MAX_LEN];
    size_t len = 0;
    EXPECT(dfn_engine_last_error(engine, msg, sizeof msg, &len), DFN_STATUS_OK);
    CHECK(len > 0 && strlen(msg) == len && strstr(msg, "output") != NULL);
    char tiny[4];
    EXPECT(dfn_engine_last_error(engine, tiny, sizeof tiny, &len), DFN_STATUS_BUFFER_TOO_SMALL);
    EXPECT(dfn_engine_last_error(NULL, msg, sizeof msg, &len), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_last_error(engine, NULL, sizeof msg, &len), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_last_error(engine, msg, sizeof msg, NULL), DFN_STATUS_NULL_ARGUMENT);
    uint32_t w, h;
    EXPECT(dfn_engine_model_size(NULL, &w, &h), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_model_size(engine, NULL, &h), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_model_size(engine, &w, NULL), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_reset(NULL), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_drop_previous(NULL), DFN_STATUS_NULL_ARGUMENT);
}

static void check_engine_new_refusals(const char *depth_path, const char *pose_path) {
    dfn_config config;
    dfn_engine *engine = NULL;
    char msg[DFN_ERROR_MAX_LEN];
    EXPECT(dfn_config_init(NULL), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_config_init(&config), DFN_STATUS_OK);
    config.depth_model_path = depth_path;
    config.pose_model_path = pose_path;
    EXPECT(dfn_engine_new(NULL, &engine, msg, sizeof msg), DFN_STATUS_NULL_ARGUMENT);
    EXPECT(dfn_engine_new(&config, NULL, msg, sizeof msg), DFN_STATUS_NULL_ARGUMENT);
    dfn_config wrong = config;
    wrong.struct_size = 8;
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_ABI_MISMATCH);
    CHECK(strstr(msg, "struct_size") != NULL);
    wrong = config;
    wrong.abi_version = DFN_ABI_VERSION + 1;
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_ABI_MISMATCH);
    wrong = config;
    wrong.pin_workers = 2;
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_INVALID_ARGUMENT);
    wrong = config;
    wrong.depth_model_path = "/nonexistent/depth.onnx";
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_MODEL_IO);
    CHECK(strstr(msg, "/nonexistent/depth.onnx") != NULL);
    wrong = config;
    wrong.pose_model_path = NULL; /* and no data either */
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_NULL_ARGUMENT);
    static const uint8_t garbage[16] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16};
    wrong = config;
    wrong.depth_model_path = NULL;
    wrong.depth_model_data = garbage;
    wrong.depth_model_len = sizeof garbage;
    dfn_status s = dfn_engine_new(&wrong, &engine, NULL, 0); /* NULL error buffer is fine */
    CHECK(s == DFN_STATUS_MODEL_INVALID || s == DFN_STATUS_MODEL_CONTRACT);
    wrong = config;
    wrong.pose_model_path = depth_path; /* a depth graph where the pose graph belongs */
    EXPECT(dfn_engine_new(&wrong, &engine, msg, sizeof msg), DFN_STATUS_MODEL_CONTRACT);
    CHECK(strstr(msg, "dfinenet.graph") != NULL);
    char small[8];
    memset(small, 'x', sizeof small);
    EXPECT(dfn_engine_new(&wrong, &engine, small, sizeof small), DFN_STATUS_MODEL_CONTRACT);
    CHECK(small[7] == '\0'); /* truncated, terminated */
    CHECK(engine == NULL);  /* out-params untouched on failure */
    dfn_engine_free(NULL);  /* a no-op */
    CHECK(strcmp(dfn_status_str(DFN_STATUS_OK), "ok") == 0);
    CHECK(strcmp(dfn_status_str(123456), "unknown status") == 0);
    CHECK(strlen(dfn_status_str(DFN_STATUS_POISONED)) > 0);
    CHECK(dfn_abi_version() == DFN_ABI_VERSION);
    CHECK(strlen(dfn_version()) >= 5);
}

int main(int argc, char **argv) {
    if (argc != 11) {
        fprintf(stderr, "usage: %s DEPTH.onnx POSE.onnx W H SCALE RGB0 DEPTH0 RGB1 DEPTH1 OUT\n", argv[0]);
        return 2;
    }
    const char *depth_path = argv[1], *pose_path = argv[2];
    uint32_t width = (uint32_t)atoi(argv[3]), height = (uint32_t)atoi(argv[4]);
    float scale = (float)atof(argv[5]);
    check_engine_new_refusals(depth_path, pose_path);

    /* the pose graph from memory, the depth graph from a file */
    size_t pose_len = 0;
    void *pose_bytes = read_file(pose_path, &pose_len);
    dfn_config config;
    EXPECT(dfn_config_init(&config), DFN_STATUS_OK);
    config.depth_model_path = depth_path;
    config.pose_model_data = (const uint8_t *)pose_bytes;
    config.pose_model_len = pose_len;
    config.pin_workers = 0;
    dfn_engine *engine = NULL;
    char msg[DFN_ERROR_MAX_LEN];
    dfn_status s = dfn_engine_new(&config, &engine, msg, sizeof msg);
    if (s != DFN_STATUS_OK) {
        fprintf(stderr, "dfn_engine_new: %s: %s\n", dfn_status_str(s), msg);
        return 1;
    }
    free(pose_bytes); /* copied by dfn_engine_new */
    uint32_t mw = 0, mh = 0;
    EXPECT(dfn_engine_model_size(engine, &mw, &mh), DFN_STATUS_OK);
    size_t n = (size_t)mw * mh;
    float *depth = (float *)calloc(n, sizeof(float));
    float *sensor = (float *)calloc((size_t)width * height, sizeof(float));
    FILE *out = fopen(argv[10], "wb");
    if (!depth || !sensor || !out) {
        return 2;
    }
    for (int k = 0; k < 2; k++) {
        size_t rgb_len = 0, depth_bytes = 0;
        uint8_t *rgb = (uint8_t *)read_file(argv[6 + 2 * k], &rgb_len);
        uint16_t *raw = (uint16_t *)read_file(argv[7 + 2 * k], &depth_bytes);
        dfn_frame frame;
        memset(&frame, 0, sizeof frame);
        frame.timestamp_us = 1000000u + (uint64_t)k * 33333u;
        frame.rgb = rgb;
        frame.rgb_len = rgb_len;
        frame.rgb_stride_bytes = 3u * width;
        frame.width = width;
        frame.height = height;
        frame.depth_format = DFN_DEPTH_U16;
        frame.depth_scale = scale;
        frame.depth = raw;
        frame.depth_len = depth_bytes / 2;
        frame.depth_stride_px = width;
        frame.fx_px = 50.0;
        frame.fy_px = 50.0;
        frame.cx_px = 31.5;
        frame.cy_px = 23.5;
        if (k == 1) {
            check_bad_arguments(engine, &frame, depth, n);
        }
        dfn_depth_out dout;
        dout.model_res = depth;
        dout.model_res_len = n;
        dout.sensor_res = sensor;
        dout.sensor_res_len = (size_t)width * height;
        dfn_frame_result result;
        s = dfn_engine_process(engine, &frame, &dout, &result);
        if (s != DFN_STATUS_OK) {
            size_t len = 0;
            dfn_engine_last_error(engine, msg, sizeof msg, &len);
            fprintf(stderr, "frame %d: %s: %s\n", k, dfn_status_str(s), msg);
            return 1;
        }
        CHECK(result.seq == (uint64_t)k + 1);
        CHECK(((result.flags & DFN_FLAG_NO_PREVIOUS_FRAME) != 0) == (k == 0));
        CHECK(result.world_from_current.quaternion_xyzw[3] >= 0.0);
        fwrite(depth, sizeof(float), n, out);
        fwrite(&result, sizeof result, 1, out);
        /* a repeated timestamp is refused and changes nothing */
        dfn_frame_result ignored;
        EXPECT(dfn_engine_process(engine, &frame, &dout, &ignored), DFN_STATUS_TIMESTAMP);
        free(rgb);
        free(raw);
    }
    fclose(out);
    EXPECT(dfn_engine_drop_previous(engine), DFN_STATUS_OK);
    EXPECT(dfn_engine_reset(engine), DFN_STATUS_OK);
    dfn_engine_free(engine);
    free(depth);
    free(sensor);
    if (failures) {
        fprintf(stderr, "%d check(s) failed\n", failures);
        return 1;
    }
    printf("ok\n");
    return 0;
}
