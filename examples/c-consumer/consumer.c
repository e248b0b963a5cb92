/*
 * The smallest program a C build system makes against an installed libdfinenet: found with
 * CMake (find_package(dfinenet), CMakeLists.txt here) or pkg-config (dfinenet.pc). It builds
 * an engine on the two graphs named on the command line, runs two synthetic 64×48 frames
 * (a gradient image, sparse depth of 2 m on every 8th pixel) and prints what came back.
 *
 * usage: dfinenet_consumer DEPTH.onnx POSE.onnx
 */
#include <dfinenet.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

enum { W = 64, H = 48 };

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: %s DEPTH.onnx POSE.onnx\n", argv[0]);
        return 2;
    }
    printf("libdfinenet %s, C ABI %u (header %d)\n", dfn_version(), dfn_abi_version(), DFN_ABI_VERSION);
    dfn_config config;
    dfn_config_init(&config);
    config.depth_model_path = argv[1];
    config.pose_model_path = argv[2];
    config.pin_workers = 0;
    dfn_engine *engine = NULL;
    char err[DFN_ERROR_MAX_LEN];
    dfn_status status = dfn_engine_new(&config, &engine, err, sizeof err);
    if (status != DFN_STATUS_OK) {
        fprintf(stderr, "dfn_engine_new: %s (%s)\n", err, dfn_status_str(status));
        return 1;
    }
    uint32_t mw = 0, mh = 0;
    dfn_engine_model_size(engine, &mw, &mh);
    float *depth_m = malloc(sizeof(float) * mw * mh);
    static uint8_t rgb[W * H * 3];
    static uint16_t raw[W * H];
    for (int i = 0; i < W * H; i++) {
        rgb[3 * i] = (uint8_t)(i % W * 4);
        rgb[3 * i + 1] = (uint8_t)(i / W * 5);
        rgb[3 * i + 2] = 128;
        raw[i] = i % 8 == 0 ? 10000 : 0; /* 2 m at 5000 units per metre */
    }
    int failed = depth_m == NULL;
    for (int k = 0; k < 2 && !failed; k++) {
        dfn_frame f = {0};
        f.timestamp_us = 1000000u + 33333u * (uint64_t)k;
        f.width = W;
        f.height = H;
        f.rgb = rgb;
        f.rgb_len = sizeof rgb;
        f.rgb_stride_bytes = 3 * W;
        f.depth_format = DFN_DEPTH_U16;
        f.depth_scale = 5000.0f;
        f.depth = raw;
        f.depth_len = W * H;
        f.depth_stride_px = W;
        f.fx_px = 50.0;
        f.fy_px = 50.0;
        f.cx_px = 31.5;
        f.cy_px = 23.5;
        dfn_depth_out out = {depth_m, (size_t)mw * mh, NULL, 0};
        dfn_frame_result r;
        status = dfn_engine_process(engine, &f, &out, &r);
        if (status != DFN_STATUS_OK) {
            size_t n = 0;
            dfn_engine_last_error(engine, err, sizeof err, &n);
            fprintf(stderr, "frame %d: %s (%s)\n", k, err, dfn_status_str(status));
            failed = 1;
            break;
        }
        double sum = 0.0;
        for (size_t i = 0; i < (size_t)mw * mh; i++) {
            sum += depth_m[i];
            failed |= !isfinite(depth_m[i]) || depth_m[i] <= 0.0f;
        }
        printf("frame %d: depth %ux%u mean %.3f m, t = [%.4f %.4f %.4f] m, flags %u\n", k, mw, mh,
               sum / ((double)mw * mh), r.world_from_current.translation_m[0], r.world_from_current.translation_m[1],
               r.world_from_current.translation_m[2], r.flags);
    }
    free(depth_m);
    dfn_engine_free(engine);
    return failed;
}
