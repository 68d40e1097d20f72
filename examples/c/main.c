/*
 * vislink from C: replays the bundled log (the same EST.csv as `vislink replay`), then runs
 * the live estimator of four points through a 2 s camera blackout and compares its
 * reconstruction with the exact image of the moving points.
 *
 * Usage: vislink_example REPLAY_SETUP REPLAY_LOG EST_OUT CAMERA_SETUP
 * Exits 0 on success, 1 on any failure (with vislink's message on stderr).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "vislink.h"

#define POINTS 4
#define FOCAL 800.0

/* Prints the failed call and vislink's message for it, and returns 1. */
static int fail(const char *call, VislinkStatus status) {
    char message[1024];
    vislink_last_error_message(message, sizeof message);
    fprintf(stderr, "%s failed (status %d): %s\n", call, (int)status, message);
    return 1;
}

/* The exact image of the points at time t: camera-frame points p0 (m), seen by a camera
 * translating at velocity v (m/s, camera frame, no rotation), are at p0 - v t. */
static void exact_image(const double p0[POINTS][3], const double v[3], double t,
                        double features[2 * POINTS], double depths[POINTS]) {
    for (int i = 0; i < POINTS; ++i) {
        double x = p0[i][0] - v[0] * t, y = p0[i][1] - v[1] * t, z = p0[i][2] - v[2] * t;
        features[2 * i] = FOCAL * x / z;
        features[2 * i + 1] = FOCAL * y / z;
        depths[i] = z;
    }
}

static int replay(const char *setup, const char *log, const char *out) {
    VislinkStatus status = vislink_replay(setup, log, out, NULL, 0);
    if (status != VISLINK_STATUS_OK) {
        return fail("vislink_replay", status);
    }
    printf("replay: estimates of %s written to %s\n", log, out);
    /* A missing file is an error code with the file's name in the message, not a crash. */
    status = vislink_replay("no-such-setup.toml", log, out, NULL, 0);
    char message[256];
    vislink_last_error_message(message, sizeof message);
    printf("replay of a missing setup: status %d, \"%.60s...\"\n", (int)status, message);
    return status == VISLINK_STATUS_REPLAY ? 0 : 1;
}

static int blackout(const char *setup) {
    VislinkEstimator *estimator = NULL;
    VislinkStatus status = vislink_estimator_new(setup, POINTS, NULL, 0, &estimator);
    if (status != VISLINK_STATUS_OK) {
        return fail("vislink_estimator_new", status);
    }
    /* Every buffer is the caller's, allocated once: nothing is allocated per period. */
    const double p0[POINTS][3] = {
        {-0.1, -0.1, 1.0}, {0.1, -0.1, 1.1}, {0.1, 0.1, 1.2}, {-0.1, 0.1, 0.9}};
    const double velocity[3] = {0.05, -0.02, 0.15};
    const double twist[6] = {velocity[0], velocity[1], velocity[2], 0.0, 0.0, 0.0};
    const double period = 0.05;
    double truth[2 * POINTS], truth_depths[POINTS], estimate[2 * POINTS];
    exact_image(p0, velocity, 0.0, truth, truth_depths);
    status = vislink_estimator_initialize(estimator, 0.0, truth, 2 * POINTS, truth_depths,
                                          POINTS, NULL, 0);
    if (status != VISLINK_STATUS_OK) {
        vislink_estimator_free(estimator);
        return fail("vislink_estimator_initialize", status);
    }
    double worst = 0.0;
    int result = 0;
    for (int k = 1; k <= 60 && result == 0; ++k) {
        double t = k * period;
        status = vislink_estimator_predict(estimator, twist, 6, period);
        if (status != VISLINK_STATUS_OK) {
            result = fail("vislink_estimator_predict", status);
            break;
        }
        exact_image(p0, velocity, t, truth, truth_depths);
        int image_lost = k > 10 && k <= 50; /* t in (0.5 s, 2.5 s]: no image */
        if (image_lost) {
            status = vislink_estimator_features(estimator, estimate, 2 * POINTS);
            if (status != VISLINK_STATUS_OK) {
                result = fail("vislink_estimator_features", status);
                break;
            }
            for (int c = 0; c < 2 * POINTS; ++c) {
                worst = fmax(worst, fabs(estimate[c] - truth[c]));
            }
        } else {
            status = vislink_estimator_measure(estimator, truth, 2 * POINTS, NULL, 0);
            if (status != VISLINK_STATUS_OK) {
                result = fail("vislink_estimator_measure", status);
            }
        }
    }
    double depths[POINTS];
    if (result == 0 && vislink_estimator_depths(estimator, depths, POINTS) != VISLINK_STATUS_OK) {
        result = fail("vislink_estimator_depths", VISLINK_STATUS_INVALID_ARGUMENT);
    }
    vislink_estimator_free(estimator);
    if (result != 0) {
        return result;
    }
    printf("blackout: 2 s without image, max reconstruction error %.3e px; "
           "depth of point 1 at t = 3 s: %.6f m (exact %.6f m)\n",
           worst, depths[0], truth_depths[0]);
    if (!(worst < 1e-6) || fabs(depths[0] - truth_depths[0]) > 1e-9) {
        fprintf(stderr, "the reconstruction is off\n");
        return 1;
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: %s REPLAY_SETUP REPLAY_LOG EST_OUT CAMERA_SETUP\n", argv[0]);
        return 2;
    }
    printf("vislink %s\n", vislink_version());
    if (replay(argv[1], argv[2], argv[3]) != 0 || blackout(argv[4]) != 0) {
        return 1;
    }
    printf("ok\n");
    return EXIT_SUCCESS;
}
