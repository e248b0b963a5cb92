/*
 * A "planner" beside dfinenet-service: subscribes to every result with `dfn_observer_*` (it
 * publishes no frames) and prints, per result, the camera's position and the depth map's
 * statistics — what a planner or a logger would read, in place in shared memory.
 *
 * usage: dfinenet_planner SERVICE_NAME [RESULTS (until none for 5 s)]
 */
#include <dfinenet.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s SERVICE_NAME [RESULTS]\n", argv[0]);
        return 2;
    }
    unsigned long wanted = argc > 2 ? strtoul(argv[2], NULL, 10) : 0;
    dfn_observer *observer = NULL;
    char err[DFN_ERROR_MAX_LEN];
    dfn_status s = dfn_observer_new(argv[1], &observer, err, sizeof err);
    if (s != DFN_STATUS_OK) {
        fprintf(stderr, "planner: cannot subscribe to '%s': %s (%s)\n", argv[1], err, dfn_status_str(s));
        return 1;
    }
    printf("planner: subscribed to '%s'\n", argv[1]);
    unsigned long seen = 0;
    int exit_code = 0;
    while (wanted == 0 || seen < wanted) {
        dfn_client_result r;
        s = dfn_observer_wait_next(observer, 5000000, &r);
        if (s == DFN_STATUS_TIMEOUT) {
            printf("planner: no result for 5 s\n");
            break;
        }
        if (s != DFN_STATUS_OK) {
            size_t n = 0;
            dfn_observer_last_error(observer, err, sizeof err, &n);
            fprintf(stderr, "planner: %s (%s)\n", err, dfn_status_str(s));
            exit_code = s == DFN_STATUS_SERVICE_GONE ? 3 : 1;
            break;
        }
        seen++;
        const dfn_shm_result_header *h = r.header;
        if (h->status != DFN_STATUS_OK) {
            printf("result %lu: client %llx frame %llu refused: %s\n", seen, (unsigned long long)h->client_id,
                   (unsigned long long)h->frame_seq, (const char *)h->error);
        } else {
            float lo = INFINITY, hi = 0.0f;
            double sum = 0.0;
            for (size_t i = 0; i < r.depth_len; i++) {
                lo = fminf(lo, r.depth[i]);
                hi = fmaxf(hi, r.depth[i]);
                sum += r.depth[i];
            }
            const double *t = h->result.world_from_current.translation_m;
            printf("result %lu: client %llx frame %llu: t = [%+.3f %+.3f %+.3f] m, depth %ux%u min %.2f mean %.2f max %.2f m, "
                   "%.1f ms after publish\n",
                   seen, (unsigned long long)h->client_id, (unsigned long long)h->frame_seq, t[0], t[1], t[2], h->depth_width,
                   h->depth_height, lo, sum / (double)(r.depth_len ? r.depth_len : 1), hi, r.end_to_end_us / 1e3);
        }
        dfn_observer_release_result(observer);
    }
    dfn_observer_free(observer);
    return exit_code;
}
