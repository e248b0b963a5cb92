// A "camera" for dfinenet-service: plays a TUM-layout folder (rgb.txt + a depth list, PNG or
// JPEG RGB, 16-bit PNG depth) at its recorded rate into the service through `dfn_client_*`,
// writing each frame in place into a loaned shared-memory slot, and prints each result's
// status, pose and end-to-end latency. Intrinsics and the depth factor come from the folder's
// calibration.txt when it has one (else the TUM fr1 camera and 5000 units per metre).
//
// usage: dfinenet_camera SERVICE_NAME TUM_DIR [DEPTH_LIST (depth.txt)] [MAX_FRAMES (all)]
// Images are decoded with stb_image (Debian's libstb).
#include <dfinenet.h>
#include <stb/stb_image.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

struct Entry {
    double t_s;
    std::string path;
};

// `timestamp path` lines of a TUM list; '#' lines are comments. Exits with file and line on
// a malformed line.
std::vector<Entry> read_list(const std::string &file) {
    std::ifstream in(file);
    if (!in) {
        std::fprintf(stderr, "camera: cannot open %s\n", file.c_str());
        std::exit(2);
    }
    std::vector<Entry> out;
    std::string line;
    for (int n = 1; std::getline(in, line); n++) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream words(line);
        Entry e;
        if (!(words >> e.t_s >> e.path)) {
            std::fprintf(stderr, "camera: %s:%d: expected 'timestamp path', got '%s'\n", file.c_str(), n, line.c_str());
            std::exit(2);
        }
        out.push_back(e);
    }
    return out;
}

struct Calibration {
    double fx = 517.3, fy = 516.5, cx = 318.6, cy = 255.3, depth_factor = 5000.0;
};

Calibration read_calibration(const std::string &dir) {
    Calibration c;
    std::ifstream in(dir + "/calibration.txt");
    std::string key;
    double value;
    while (in >> key) {
        if (key[0] == '#') {
            std::string rest;
            std::getline(in, rest);
            continue;
        }
        if (!(in >> value)) break;
        if (key == "fx") c.fx = value;
        if (key == "fy") c.fy = value;
        if (key == "cx") c.cx = value;
        if (key == "cy") c.cy = value;
        if (key == "depth_factor") c.depth_factor = value;
    }
    return c;
}

struct Freer {
    void operator()(void *p) const { stbi_image_free(p); }
};

std::string last_error(const dfn_client *client) {
    char buf[DFN_ERROR_MAX_LEN];
    size_t n = 0;
    dfn_client_last_error(client, buf, sizeof buf, &n);
    return buf;
}

}  // namespace

int main(int argc, char **argv) {
    if (argc < 3) {
        std::fprintf(stderr, "usage: %s SERVICE_NAME TUM_DIR [DEPTH_LIST] [MAX_FRAMES]\n", argv[0]);
        return 2;
    }
    const std::string service = argv[1], dir = argv[2];
    const std::string depth_list = argc > 3 ? argv[3] : "depth.txt";
    const size_t max_frames = argc > 4 ? std::strtoul(argv[4], nullptr, 10) : SIZE_MAX;
    const std::vector<Entry> rgb = read_list(dir + "/rgb.txt"), depth = read_list(dir + "/" + depth_list);
    const Calibration cal = read_calibration(dir);
    if (rgb.empty() || depth.empty()) {
        std::fprintf(stderr, "camera: %s has no frames\n", dir.c_str());
        return 2;
    }

    // The geometry of the first image is the client's (every frame of a stream has it).
    int w = 0, h = 0, channels = 0;
    if (!stbi_info((dir + "/" + rgb[0].path).c_str(), &w, &h, &channels)) {
        std::fprintf(stderr, "camera: %s: %s\n", rgb[0].path.c_str(), stbi_failure_reason());
        return 2;
    }
    dfn_client_config config;
    dfn_client_config_init(&config);
    config.service_name = service.c_str();
    config.width = static_cast<uint32_t>(w);
    config.height = static_cast<uint32_t>(h);
    config.depth_format = DFN_DEPTH_U16;
    dfn_client *client = nullptr;
    char err[DFN_ERROR_MAX_LEN];
    dfn_status s = dfn_client_new(&config, &client, err, sizeof err);
    if (s != DFN_STATUS_OK) {
        std::fprintf(stderr, "camera: cannot connect to '%s': %s (%s)\n", service.c_str(), err, dfn_status_str(s));
        return 1;
    }
    std::printf("camera: %zu frames of %dx%d from %s to '%s'\n", std::min(rgb.size(), max_frames), w, h, dir.c_str(),
                service.c_str());

    const auto start = std::chrono::steady_clock::now();
    size_t answered = 0, refused = 0;
    int exit_code = 0;
    for (size_t k = 0; k < rgb.size() && k < max_frames; k++) {
        // The depth image nearest in time.
        const Entry &d = *std::min_element(depth.begin(), depth.end(), [&](const Entry &a, const Entry &b) {
            return std::fabs(a.t_s - rgb[k].t_s) < std::fabs(b.t_s - rgb[k].t_s);
        });
        // Recorded rate: frame k goes out (t_k - t_0) after the first.
        std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<int64_t>((rgb[k].t_s - rgb[0].t_s) * 1e6)));

        int iw, ih, ic, dw, dh, dc;
        std::unique_ptr<stbi_uc, Freer> image(stbi_load((dir + "/" + rgb[k].path).c_str(), &iw, &ih, &ic, 3));
        std::unique_ptr<stbi_us, Freer> raw(stbi_load_16((dir + "/" + d.path).c_str(), &dw, &dh, &dc, 1));
        if (!image || !raw) {
            std::fprintf(stderr, "camera: frame %zu: %s\n", k, stbi_failure_reason());
            exit_code = 1;
            break;
        }
        if (iw != w || ih != h || dw != w || dh != h) {
            std::fprintf(stderr, "camera: frame %zu is %dx%d / %dx%d, the stream is %dx%d: skipped\n", k, iw, ih, dw, dh, w, h);
            continue;
        }
        dfn_frame_slot slot;
        if ((s = dfn_client_loan_frame(client, &slot)) != DFN_STATUS_OK) {
            std::fprintf(stderr, "camera: loan: %s\n", last_error(client).c_str());
            exit_code = 1;
            break;
        }
        for (int y = 0; y < h; y++) {
            std::memcpy(slot.rgb + static_cast<size_t>(y) * slot.rgb_stride_bytes, image.get() + static_cast<size_t>(y) * w * 3, static_cast<size_t>(w) * 3);
            std::memcpy(static_cast<uint16_t *>(slot.depth) + static_cast<size_t>(y) * slot.depth_stride_px,
                        raw.get() + static_cast<size_t>(y) * w, static_cast<size_t>(w) * sizeof(uint16_t));
        }
        dfn_client_frame_info info = {};
        info.timestamp_us = static_cast<uint64_t>(rgb[k].t_s * 1e6);
        info.fx_px = cal.fx;
        info.fy_px = cal.fy;
        info.cx_px = cal.cx;
        info.cy_px = cal.cy;
        info.depth_scale = static_cast<float>(cal.depth_factor);
        uint64_t seq = 0;
        if ((s = dfn_client_publish(client, &info, &seq)) != DFN_STATUS_OK) {
            std::fprintf(stderr, "camera: publish: %s\n", last_error(client).c_str());
            exit_code = 1;
            break;
        }
        dfn_client_result r;
        s = dfn_client_wait_result(client, seq, 1000000, &r);
        if (s == DFN_STATUS_TIMEOUT) {
            std::printf("frame %llu: no result within 1 s (superseded, or the engine is slower than the camera)\n",
                        static_cast<unsigned long long>(seq));
            continue;
        }
        if (s != DFN_STATUS_OK) {
            std::fprintf(stderr, "camera: frame %llu: %s (%s)\n", static_cast<unsigned long long>(seq), last_error(client).c_str(),
                         dfn_status_str(s));
            exit_code = 1;
            break;
        }
        if (r.header->status != DFN_STATUS_OK) {
            refused++;
            std::printf("frame %llu: refused (%s): %s\n", static_cast<unsigned long long>(seq), dfn_status_str(r.header->status),
                        reinterpret_cast<const char *>(r.header->error));
        } else {
            answered++;
            const double *t = r.header->result.world_from_current.translation_m;
            std::printf("frame %llu: t = [%+.3f %+.3f %+.3f] m, depth %ux%u, engine %.1f ms, end-to-end %.1f ms\n",
                        static_cast<unsigned long long>(seq), t[0], t[1], t[2], r.header->depth_width, r.header->depth_height,
                        r.header->result.timings.total_us / 1e3, r.end_to_end_us / 1e3);
        }
        dfn_client_release_result(client);
    }
    std::printf("camera: %zu answered, %zu refused\n", answered, refused);
    dfn_client_free(client);
    return exit_code;
}
