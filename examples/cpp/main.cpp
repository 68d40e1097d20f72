// Image-based visual servoing of four points with a free-flying camera (C++17), through a
// camera failure: from t = 1.6 s on the image is lost for good, and the control law
// v = -lambda L^+ (s - s*) keeps running on vislink's reconstructed features and depths
// until the camera reaches its goal pose. The world is simulated here, exactly: the points
// are fixed, the camera moves under the held twist by the SE(3) exponential.
//
// Usage: vislink_ibvs SETUP.toml     (the camera setup, camera.toml beside this file)
// Exits 0 when the task converged (final error under 0.1 px, checked on the true image).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "vislink.h"

namespace {

constexpr int kPoints = 4;
constexpr double kFocal = 800.0;  // px, as in camera.toml
constexpr double kPeriod = 0.04;  // s, the control period
constexpr int kSteps = 300;       // 12 s
constexpr int kFailure = 40;      // the last image is taken at step 39
constexpr double kGain = 1.2;     // lambda, 1/s

using Vec3 = std::array<double, 3>;
using Points = std::array<Vec3, kPoints>;
using Features = std::array<double, 2 * kPoints>;
using Twist = std::array<double, 6>;

// The owner of a vislink estimator handle: every failed call throws with vislink's message.
class Estimator {
 public:
  Estimator(const char* setup, int points) {
    check(vislink_estimator_new(setup, points, nullptr, 0, &handle_), "vislink_estimator_new");
  }
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;
  ~Estimator() { vislink_estimator_free(handle_); }

  void initialize(double t, const Features& features, const std::array<double, kPoints>& depths) {
    check(vislink_estimator_initialize(handle_, t, features.data(), features.size(), depths.data(),
                                       depths.size(), nullptr, 0),
          "vislink_estimator_initialize");
  }
  void predict(const Twist& twist, double period) {
    check(vislink_estimator_predict(handle_, twist.data(), twist.size(), period),
          "vislink_estimator_predict");
  }
  void measure(const Features& features) {
    check(vislink_estimator_measure(handle_, features.data(), features.size(), nullptr, 0),
          "vislink_estimator_measure");
  }
  void features(Features& out) const {
    check(vislink_estimator_features(handle_, out.data(), out.size()), "vislink_estimator_features");
  }
  void depths(std::array<double, kPoints>& out) const {
    check(vislink_estimator_depths(handle_, out.data(), out.size()), "vislink_estimator_depths");
  }
  VislinkEstimateStatus status() const {
    VislinkEstimateStatus status{};
    check(vislink_estimator_status(handle_, &status), "vislink_estimator_status");
    return status;
  }

 private:
  static void check(VislinkStatus status, const char* call) {
    if (status == VISLINK_STATUS_OK) return;
    std::array<char, 1024> message{};
    vislink_last_error_message(message.data(), message.size());
    throw std::runtime_error(std::string(call) + ": " + message.data());
  }
  VislinkEstimator* handle_ = nullptr;
};

Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// The points in the camera frame after the camera moved for `dt` under `twist` (its body
// twist, camera frame): the camera's displacement is exp(dt xi) = (R, p), so a fixed point
// P becomes R^T (P - p). R by Rodrigues' formula, p = V v dt with SE(3)'s V matrix.
void move_camera(Points& points, const Twist& twist, double dt) {
  const Vec3 v{twist[0] * dt, twist[1] * dt, twist[2] * dt};
  const Vec3 w{twist[3] * dt, twist[4] * dt, twist[5] * dt};
  const double theta = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  // a = sin/theta, b = (1 - cos)/theta^2, c = (theta - sin)/theta^3 (series near 0).
  double a = 1.0 - theta * theta / 6.0, b = 0.5 - theta * theta / 24.0,
         c = 1.0 / 6.0 - theta * theta / 120.0;
  if (theta > 1e-4) {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / (theta * theta);
    c = (theta - std::sin(theta)) / (theta * theta * theta);
  }
  const Vec3 wv = cross(w, v), wwv = cross(w, wv);
  Vec3 p{};
  for (int i = 0; i < 3; ++i) p[i] = v[i] + b * wv[i] + c * wwv[i];
  for (Vec3& point : points) {
    const Vec3 d{point[0] - p[0], point[1] - p[1], point[2] - p[2]};
    // R^T d = d - a (w x d) + b (w x (w x d)): the rotation by -theta about w.
    const Vec3 wd = cross(w, d), wwd = cross(w, wd);
    for (int i = 0; i < 3; ++i) point[i] = d[i] - a * wd[i] + b * wwd[i];
  }
}

// The camera's image of the points: X = f x / z, Y = f y / z (px from the principal point).
Features project(const Points& points) {
  Features s{};
  for (int i = 0; i < kPoints; ++i) {
    s[2 * i] = kFocal * points[i][0] / points[i][2];
    s[2 * i + 1] = kFocal * points[i][1] / points[i][2];
  }
  return s;
}

// The IBVS law v = -lambda L^+ (s - s*), with the points' interaction matrix L (2 rows per
// point, in pixels) at the features s and depths z; L^+ e by the normal equations.
Twist control(const Features& s, const Features& goal, const std::array<double, kPoints>& z) {
  std::array<std::array<double, 7>, 6> normal{};  // [L^T L | -lambda L^T e]
  for (int i = 0; i < kPoints; ++i) {
    const double x = s[2 * i] / kFocal, y = s[2 * i + 1] / kFocal, iz = 1.0 / z[i];
    const std::array<std::array<double, 6>, 2> rows{{
        {-iz, 0.0, x * iz, x * y, -(1.0 + x * x), y},
        {0.0, -iz, y * iz, 1.0 + y * y, -x * y, -x},
    }};
    for (int r = 0; r < 2; ++r) {
      const double e = s[2 * i + r] - goal[2 * i + r];
      for (int j = 0; j < 6; ++j) {
        const double lj = kFocal * rows[r][j];
        for (int k = 0; k < 6; ++k) normal[j][k] += lj * kFocal * rows[r][k];
        normal[j][6] -= kGain * lj * e;
      }
    }
  }
  // Gaussian elimination with partial pivoting.
  for (int col = 0; col < 6; ++col) {
    int pivot = col;
    for (int r = col + 1; r < 6; ++r)
      if (std::abs(normal[r][col]) > std::abs(normal[pivot][col])) pivot = r;
    std::swap(normal[col], normal[pivot]);
    for (int r = col + 1; r < 6; ++r) {
      const double factor = normal[r][col] / normal[col][col];
      for (int k = col; k < 7; ++k) normal[r][k] -= factor * normal[col][k];
    }
  }
  Twist v{};
  for (int r = 5; r >= 0; --r) {
    double sum = normal[r][6];
    for (int k = r + 1; k < 6; ++k) sum -= normal[r][k] * v[k];
    v[r] = sum / normal[r][r];
  }
  return v;
}

double rms(const Features& a, const Features& b) {
  double sum = 0.0;
  for (int c = 0; c < 2 * kPoints; ++c) sum += (a[c] - b[c]) * (a[c] - b[c]);
  return std::sqrt(sum / kPoints);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s SETUP.toml\n", argv[0]);
    return 2;
  }
#ifdef VISLINK_HAVE_VISP
  std::printf(
      "ViSP (libvisp-dev) found; this example runs its self-contained simulator (the ViSP "
      "client is visp_pioneer.cpp)\n");
#else
  std::printf("ViSP (libvisp-dev) not found: running the self-contained simulator\n");
#endif
  try {
    // The target: a 0.2 m square, seen at first about 0.9 m away, turned by 0.35 rad about
    // the optical axis and tilted by 0.2 rad; the goal image is the square facing the camera,
    // centred 0.5 m ahead.
    Points world{};
    const double corners[kPoints][2] = {{-0.1, -0.1}, {0.1, -0.1}, {0.1, 0.1}, {-0.1, 0.1}};
    const double roll = 0.35, tilt = 0.2;
    for (int i = 0; i < kPoints; ++i) {
      const double x = std::cos(roll) * corners[i][0] - std::sin(roll) * corners[i][1];
      const double y = std::sin(roll) * corners[i][0] + std::cos(roll) * corners[i][1];
      world[i] = {std::cos(tilt) * x + 0.06, y - 0.04, -std::sin(tilt) * x + 0.9};
    }
    const Features goal{-160.0, -160.0, 160.0, -160.0, 160.0, 160.0, -160.0, 160.0};
    Estimator estimator(argv[1], kPoints);
    std::array<double, kPoints> depths{};
    for (int i = 0; i < kPoints; ++i) depths[i] = world[i][2];
    Features s = project(world);
    estimator.initialize(0.0, s, depths);
    std::printf("initial error %.1f px (rms over the points)\n", rms(s, goal));
    double worst_reconstruction = 0.0;
    for (int k = 0; k < kSteps; ++k) {
      const bool image = k < kFailure;
      if (image && k > 0) estimator.measure(project(world));
      if (k == kFailure)
        std::printf("t = %.2f s: camera failure, the image is lost for good\n", k * kPeriod);
      estimator.features(s);  // the measured features, or vislink's reconstruction
      estimator.depths(depths);
      if (!image) worst_reconstruction = std::max(worst_reconstruction, rms(s, project(world)));
      const Twist v = control(s, goal, depths);
      estimator.predict(v, kPeriod);
      move_camera(world, v, kPeriod);
      if (estimator.status().health == VISLINK_HEALTH_OUT_OF_VIEW)
        std::printf("t = %.2f s: a reconstructed point left the image\n", (k + 1) * kPeriod);
    }
    const double final_error = rms(project(world), goal);
    std::printf("largest reconstruction error without image: %.3e px\n", worst_reconstruction);
    std::printf("final error after %.1f s, %.1f s of them without image: %.3e px (true image)\n",
                kSteps * kPeriod, (kSteps - kFailure) * kPeriod, final_error);
    if (!(final_error < 0.1)) {
      std::fprintf(stderr, "the task did not converge\n");
      return 1;
    }
    std::printf("reached the goal\n");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
