/*
 * Runs N frames through libdfinenet and prints the fixed-memory footprint: with the
 * default config the frame path makes no heap allocation after dfn_engine_new.
 * Under valgrind, with XTREE given, it asks memcheck to dump its heap tree right before and
 * right after the frame loop (XTREE.before.kcg, XTREE.after.kcg): the allocation and free
 * counts in their "totals:" lines must be equal, for N = K and N = 2K frames
 * (tests/tests/c_api.rs checks that). The whole run's "total heap usage" is not compared:
 * model loading varies by ±1 allocation from run to run (tract's optimizer walks hash maps
 * whose order depends on std's per-process random seed).
 *
 * usage: dfinenet_frames DEPTH.onnx POSE.onnx W H SCALE RGB0 DEPTH0 RGB1 DEPTH1 N [XTREE]
 * prints: "frames N high_water BYTES overflows COUNT loop_start_high_water BYTES", the last the
 * fixed memory's high-water mark right before the frame loop (after the engine's warm-up)
 */
#include "dfinenet.h"
#include "test_support.h"

#include <stdio.h>
#include <stdlib.h>
#include <valgrind/valgrind.h>

/* Asks memcheck for its heap tree now (a no-op outside valgrind). */
static void dump_heap_tree(const char *prefix, const char *phase) {
    if (!prefix || !RUNNING_ON_VALGRIND) return;
    char command[4096];
    snprintf(command, sizeof command, "xtmemory %s.%s.kcg", prefix, phase);
    VALGRIND_MONITOR_COMMAND(command);
}

int main(int argc, char **argv) {
    if (argc != 11 && argc != 12) {
        fprintf(stderr, "usage: %s DEPTH POSE W H SCALE RGB0 DEPTH0 RGB1 DEPTH1 N [XTREE]\n", argv[0]);
        return 2;
    }
    uint32_t w = (uint32_t)atoi(argv[3]), h = (uint32_t)atoi(argv[4]);
    float scale = (float)atof(argv[5]);
    void *rgb[2] = {read_file(argv[6], NULL), read_file(argv[8], NULL)};
    void *depth[2] = {read_file(argv[7], NULL), read_file(argv[9], NULL)};
    long frames = atol(argv[10]);
    const char *xtree = argc == 12 ? argv[11] : NULL;

    dfn_config config;
    dfn_config_init(&config);
    config.depth_model_path = argv[1];
    config.pose_model_path = argv[2];
    config.pin_workers = 0;
    dfn_engine *engine = NULL;
    char err[DFN_ERROR_MAX_LEN];
    if (dfn_engine_new(&config, &engine, err, sizeof err) != DFN_STATUS_OK) {
        fprintf(stderr, "dfn_engine_new: %s\n", err);
        return 1;
    }
    float *out = (float *)malloc(sizeof(float) * w * h); /* made once, before the frame loop */
    dfn_frame_result result;
    dfn_memory_stats at_loop_start;
    dfn_memory_stats_get(&at_loop_start);
    dump_heap_tree(xtree, "before");
    for (long k = 0; k < frames; k++) {
        dfn_frame frame = {0};
        frame.timestamp_us = 1000000u + 33333u * (uint64_t)k;
        frame.rgb = (const uint8_t *)rgb[k % 2];
        frame.rgb_len = (size_t)w * h * 3;
        frame.rgb_stride_bytes = (size_t)w * 3;
        frame.width = w;
        frame.height = h;
        frame.depth_format = DFN_DEPTH_U16;
        frame.depth_scale = scale;
        frame.depth = depth[k % 2];
        frame.depth_len = (size_t)w * h;
        frame.depth_stride_px = w;
        frame.fx_px = 50.0;
        frame.fy_px = 50.0;
        frame.cx_px = 31.5;
        frame.cy_px = 23.5;
        dfn_depth_out dout = {out, (size_t)w * h, NULL, 0};
        dfn_status s = dfn_engine_process(engine, &frame, &dout, &result);
        if (s != DFN_STATUS_OK) {
            fprintf(stderr, "frame %ld: %s\n", k, dfn_status_str(s));
            return 1;
        }
    }
    dump_heap_tree(xtree, "after");
    dfn_memory_stats m;
    dfn_memory_stats_get(&m);
    printf("frames %ld high_water %llu overflows %llu loop_start_high_water %llu\n", frames,
           (unsigned long long)m.high_water_bytes, (unsigned long long)m.overflow_allocations,
           (unsigned long long)at_loop_start.high_water_bytes);
    dfn_engine_free(engine);
    free(out);
    for (int i = 0; i < 2; i++) {
        free(rgb[i]);
        free(depth[i]);
    }
    return failures ? 1 : 0;
}
