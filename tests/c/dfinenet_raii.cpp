// A C++17 consumer: the handle in a std::unique_ptr with dfn_engine_free as deleter,
// buffers in std::vector, errors as exceptions at the boundary of the caller's code.
// Same arguments and output file format as dfinenet_roundtrip.c (tests/tests/c_api.rs).
#include "dfinenet.h"

#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

static_assert(sizeof(dfn_frame_result) == 472, "dfn_frame_result layout");

namespace {

struct EngineDeleter {
    void operator()(dfn_engine *e) const noexcept { dfn_engine_free(e); }
};
using Engine = std::unique_ptr<dfn_engine, EngineDeleter>;

std::vector<char> slurp(const std::string &path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot open " + path);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

[[noreturn]] void fail(dfn_engine *engine, dfn_status s, const char *what) {
    char msg[DFN_ERROR_MAX_LEN] = {0};
    size_t len = 0;
    if (engine) dfn_engine_last_error(engine, msg, sizeof msg, &len);
    throw std::runtime_error(std::string(what) + ": " + dfn_status_str(s) + ": " + msg);
}

Engine make_engine(const std::string &depth, const std::string &pose) {
    dfn_config config;
    dfn_config_init(&config);
    config.depth_model_path = depth.c_str();
    config.pose_model_path = pose.c_str();
    config.pin_workers = 0;
    dfn_engine *raw = nullptr;
    char msg[DFN_ERROR_MAX_LEN] = {0};
    if (dfn_status s = dfn_engine_new(&config, &raw, msg, sizeof msg); s != DFN_STATUS_OK) {
        throw std::runtime_error(std::string("dfn_engine_new: ") + msg);
    }
    return Engine(raw);
}

}  // namespace

int main(int argc, char **argv) {
    if (argc != 11) {
        std::cerr << "usage: " << argv[0] << " DEPTH.onnx POSE.onnx W H SCALE RGB0 DEPTH0 RGB1 DEPTH1 OUT\n";
        return 2;
    }
    try {
        Engine engine = make_engine(argv[1], argv[2]);
        const uint32_t width = static_cast<uint32_t>(std::stoul(argv[3]));
        const uint32_t height = static_cast<uint32_t>(std::stoul(argv[4]));
        const float scale = std::stof(argv[5]);
        uint32_t mw = 0, mh = 0;
        if (dfn_status s = dfn_engine_model_size(engine.get(), &mw, &mh); s != DFN_STATUS_OK) fail(engine.get(), s, "model_size");
        std::vector<float> depth(static_cast<size_t>(mw) * mh);
        std::ofstream out(argv[10], std::ios::binary);
        for (int k = 0; k < 2; ++k) {
            const std::vector<char> rgb = slurp(argv[6 + 2 * k]);
            const std::vector<char> raw = slurp(argv[7 + 2 * k]);
            std::vector<uint16_t> samples(raw.size() / 2);
            std::copy(raw.begin(), raw.end(), reinterpret_cast<char *>(samples.data()));
            dfn_frame frame{};
            frame.timestamp_us = 1000000u + static_cast<uint64_t>(k) * 33333u;
            frame.rgb = reinterpret_cast<const uint8_t *>(rgb.data());
            frame.rgb_len = rgb.size();
            frame.rgb_stride_bytes = 3u * width;
            frame.width = width;
            frame.height = height;
            frame.depth_format = DFN_DEPTH_U16;
            frame.depth_scale = scale;
            frame.depth = samples.data();
            frame.depth_len = samples.size();
            frame.depth_stride_px = width;
            frame.fx_px = 50.0;
            frame.fy_px = 50.0;
            frame.cx_px = 31.5;
            frame.cy_px = 23.5;
            dfn_depth_out dout{depth.data(), depth.size(), nullptr, 0};
            dfn_frame_result result{};
            if (dfn_status s = dfn_engine_process(engine.get(), &frame, &dout, &result); s != DFN_STATUS_OK) {
                fail(engine.get(), s, "process");
            }
            out.write(reinterpret_cast<const char *>(depth.data()), static_cast<std::streamsize>(depth.size() * sizeof(float)));
            out.write(reinterpret_cast<const char *>(&result), sizeof result);
        }
    } catch (const std::exception &e) {
        std::cerr << e.what() << "\n";
        return 1;
    }
    std::cout << "ok\n";
    return 0;
}
