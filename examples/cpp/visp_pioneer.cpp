// A ViSP client of vislink (C++17, built only where ViSP is installed): ViSP's simulated
// Pioneer mobile robot with a pan head (vpSimulatorPioneerPan) servos its camera on the
// four corners of a square with ViSP's vpServo (eye-in-hand, L cVe eJe, the robot's own cVe
// and eJe), through a camera failure. From t = 2 s on the image is lost for good: vpServo
// keeps running on the points and depths that vislink's live estimator reconstructs, through
// the C ABI, from the robot's joint velocities alone (vislink's `superscout` robot with
// ViSP's Pioneer-pan geometry, pioneer-pan.toml beside this file).
//
// The truth is ViSP's: the simulator's camera pose (getPosition, wMc) and ViSP's projection
// of the 3D points (vpPoint::track). The run succeeds when that true image reaches the goal.
//
// Usage: vislink_visp_pioneer SETUP.toml     (pioneer-pan.toml)
// Exits 0 when the task converged: every true feature within 1e-4 (normalized image
// coordinates, 0.08 px) of its goal, after 38 s without image.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpPoint.h>
#include <visp3/robot/vpSimulatorPioneerPan.h>
#include <visp3/visual_features/vpFeatureBuilder.h>
#include <visp3/visual_features/vpFeaturePoint.h>
#include <visp3/vs/vpServo.h>

#include "vislink.h"

namespace {

constexpr int kPoints = 4;
constexpr double kFocal = 800.0;    // px, as in pioneer-pan.toml
constexpr double kPeriod = 0.04;    // s, ViSP's default sampling time, set explicitly
constexpr int kSteps = 1000;        // 40 s
constexpr int kFailure = 50;        // the last image is taken at step 49 (t = 1.96 s)
constexpr double kGain = 0.4;       // vpServo's lambda, 1/s
constexpr double kTolerance = 1e-4; // the true features' largest error at the end

using Features = std::array<double, 2 * kPoints>;
using Depths = std::array<double, kPoints>;
using Inputs = std::array<double, 3>;

// The owner of a vislink estimator handle: every failed call throws with vislink's message.
class Estimator {
 public:
  explicit Estimator(const char* setup) {
    check(vislink_estimator_new(setup, kPoints, nullptr, 0, &handle_), "vislink_estimator_new");
    VislinkEstimatorInfo info{};
    check(vislink_estimator_info(handle_, &info), "vislink_estimator_info");
    if (info.inputs != 3 || info.configuration != 4) {
      vislink_estimator_free(handle_);
      throw std::runtime_error("the setup's robot is not a Super-Scout (3 inputs, 4 coordinates)");
    }
  }
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;
  ~Estimator() { vislink_estimator_free(handle_); }

  // Starts from a full image and its true depths; the configuration is vislink's default
  // start, zeros: the pan at 0 as on ViSP's simulator at its creation (x, y and the heading
  // do not enter the Super-Scout's Jacobian).
  void initialize(const Features& features, const Depths& depths) {
    check(vislink_estimator_initialize(handle_, 0.0, features.data(), features.size(),
                                       depths.data(), depths.size(), nullptr, 0),
          "vislink_estimator_initialize");
  }
  void predict(const Inputs& inputs, double period) {
    check(vislink_estimator_predict(handle_, inputs.data(), inputs.size(), period),
          "vislink_estimator_predict");
  }
  void measure(const Features& features) {
    check(vislink_estimator_measure(handle_, features.data(), features.size(), nullptr, 0),
          "vislink_estimator_measure");
  }
  void features(Features& out) const {
    check(vislink_estimator_features(handle_, out.data(), out.size()), "vislink_estimator_features");
  }
  void depths(Depths& out) const {
    check(vislink_estimator_depths(handle_, out.data(), out.size()), "vislink_estimator_depths");
  }
  VislinkHealth health() const {
    VislinkEstimateStatus status{};
    check(vislink_estimator_status(handle_, &status), "vislink_estimator_status");
    return status.health;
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

// ViSP's joint velocities (v, w, qdot_pan) as vislink's Super-Scout inputs (v, omega, varpi):
// ViSP's pan angle q turns the camera clockwise seen from above (its eJe: the rotation
// about the camera's downward y is qdot - w), vislink's pan counter-clockwise, so varpi is
// -qdot. The cart's v and w are the same.
Inputs superscout_inputs(const vpColVector& qdot) { return {qdot[0], qdot[1], -qdot[2]}; }

// vislink's prediction of one period of ViSP's simulator. vpSimulatorPioneerPan moves the
// robot by one explicit Euler step per period: the cart slides v dt straight along its old
// heading, then the heading turns by w dt and the pan by qdot dt. That end pose is exactly
// the straight slide (inputs (2 v, 0, 0) over dt / 2) followed by the turn in place
// (inputs (0, 2 w, 2 varpi) over dt / 2), which is what vislink integrates here. Fed the
// velocities as held over the period instead, vislink would follow the true arc of the
// unicycle, which ViSP's Euler step does not (see the held-input comparison in main).
void predict_euler_step(Estimator& estimator, const Inputs& u, double dt) {
  estimator.predict({2.0 * u[0], 0.0, 0.0}, 0.5 * dt);
  estimator.predict({0.0, 2.0 * u[1], 2.0 * u[2]}, 0.5 * dt);
}

// ViSP's image of the points seen from the camera pose cMo (the target in the camera frame):
// pixel coordinates relative to the principal point (f x, f y) and the depths.
void project(std::vector<vpPoint>& points, const vpHomogeneousMatrix& cMo, Features& s,
             Depths& z) {
  for (int i = 0; i < kPoints; ++i) {
    points[i].track(cMo);
    s[2 * i] = kFocal * points[i].get_x();
    s[2 * i + 1] = kFocal * points[i].get_y();
    z[i] = points[i].get_Z();
  }
}

double largest_difference(const Features& a, const Features& b) {
  double worst = 0.0;
  for (int c = 0; c < 2 * kPoints; ++c) worst = std::max(worst, std::abs(a[c] - b[c]));
  return worst;
}

double largest_difference(const Depths& a, const Depths& b) {
  double worst = 0.0;
  for (int i = 0; i < kPoints; ++i) worst = std::max(worst, std::abs(a[i] - b[i]));
  return worst;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s SETUP.toml\n", argv[0]);
    return 2;
  }
  std::printf("ViSP %d.%d.%d: vpSimulatorPioneerPan servoed by vpServo on vislink's "
              "reconstruction\n",
              VISP_VERSION_MAJOR, VISP_VERSION_MINOR, VISP_VERSION_PATCH);
  try {
    vpSimulatorPioneerPan robot;
    robot.setSamplingTime(kPeriod);
    const double dt = robot.getSamplingTime();

    // The target: a 0.2 m square on a vertical plane, its centre 0.05 m below the camera's
    // height, first seen 1.4 m ahead and 0.35 m to the right, turned by 0.3 rad about the
    // vertical. The goal: the square facing the camera, 0.8 m ahead, centred horizontally
    // (a pose the camera reaches: it moves in its horizontal plane and turns about the
    // vertical, and its height is that of the start).
    vpHomogeneousMatrix wMc;
    robot.getPosition(wMc);
    const vpHomogeneousMatrix c0Mo(0.35, 0.05, 1.4, 0.0, 0.3, 0.0);
    const vpHomogeneousMatrix cdMo(0.0, 0.05, 0.8, 0.0, 0.0, 0.0);
    const vpHomogeneousMatrix wMo = wMc * c0Mo;
    const double corners[kPoints][2] = {{-0.1, -0.1}, {0.1, -0.1}, {0.1, 0.1}, {-0.1, 0.1}};
    std::vector<vpPoint> points;  // in the target's frame, projected with cMo = wMc^-1 wMo
    for (const auto& corner : corners) points.emplace_back(corner[0], corner[1], 0.0);

    // vpServo: four vpFeaturePoint (x, y, with the depth in their interaction matrix) and
    // their goals, eye-in-hand with the robot's cVe and eJe, the current interaction matrix.
    std::array<vpFeaturePoint, kPoints> s, sd;
    vpServo task;
    task.setServo(vpServo::EYEINHAND_L_cVe_eJe);
    task.setInteractionMatrixType(vpServo::CURRENT, vpServo::PSEUDO_INVERSE);
    task.setLambda(kGain);
    for (int i = 0; i < kPoints; ++i) {
      vpPoint goal(corners[i][0], corners[i][1], 0.0);
      goal.track(cdMo);
      vpFeatureBuilder::create(sd[i], goal);
      task.addFeature(s[i], sd[i]);
    }
    Features goal{};
    for (int i = 0; i < kPoints; ++i) {
      goal[2 * i] = kFocal * sd[i].get_x();
      goal[2 * i + 1] = kFocal * sd[i].get_y();
    }

    // vislink's estimator, and a second one fed ViSP's velocities as held over each period
    // (the continuous robot's motion), for comparison only: the servo never reads it.
    Estimator estimator(argv[1]), held(argv[1]);
    Features truth{}, seen{};
    Depths true_depths{}, depths{};
    project(points, wMc.inverse() * wMo, truth, true_depths);
    estimator.initialize(truth, true_depths);
    held.initialize(truth, true_depths);
    std::printf("initial error %.1f px (largest over the features)\n",
                largest_difference(truth, goal));

    vpColVector v_max(3);
    v_max[0] = robot.getMaxTranslationVelocity();
    v_max[1] = robot.getMaxRotationVelocity();
    v_max[2] = robot.getMaxRotationVelocity();
    bool left_image = false;
    double converged_at = -1.0;  // when the true error first fell under the tolerance
    for (int k = 0; k < kSteps; ++k) {
      robot.getPosition(wMc);
      project(points, wMc.inverse() * wMo, truth, true_depths);
      const bool image = k < kFailure;
      if (image && k > 0) {
        estimator.measure(truth);
        held.measure(truth);
      }
      if (converged_at < 0.0 && largest_difference(truth, goal) < kTolerance * kFocal)
        converged_at = k * dt;
      if (k == kFailure)
        std::printf("t = %.2f s: camera failure, the image is lost for good (error %.1f px)\n",
                    k * dt, largest_difference(truth, goal));
      // The features vpServo runs on: the measured ones, or vislink's reconstruction.
      estimator.features(seen);
      estimator.depths(depths);
      for (int i = 0; i < kPoints; ++i)
        s[i].buildFrom(seen[2 * i] / kFocal, seen[2 * i + 1] / kFocal, depths[i]);
      task.set_cVe(robot.get_cVe());
      vpMatrix eJe;
      robot.get_eJe(eJe);
      task.set_eJe(eJe);
      // The simulator saturates the velocities it is sent (all scaled by one factor); the
      // estimator must be fed what the robot does, so they are saturated here, once. The
      // scaling can leave the largest one a rounding error above its limit, which would make
      // the simulator scale them again: it is clamped to the limit.
      vpColVector qdot = vpRobot::saturateVelocities(task.computeControlLaw(), v_max);
      for (unsigned int j = 0; j < 3; ++j) qdot[j] = std::clamp(qdot[j], -v_max[j], v_max[j]);
      const Inputs u = superscout_inputs(qdot);
      predict_euler_step(estimator, u, dt);
      held.predict(u, dt);
      robot.setVelocity(vpRobot::ARTICULAR_FRAME, qdot);
      if (!left_image && estimator.health() == VISLINK_HEALTH_OUT_OF_VIEW) {
        std::printf("t = %.2f s: a reconstructed point left the image\n", (k + 1) * dt);
        left_image = true;
      }
    }

    robot.getPosition(wMc);
    project(points, wMc.inverse() * wMo, truth, true_depths);
    estimator.features(seen);
    estimator.depths(depths);
    const double blackout = (kSteps - kFailure) * dt;
    std::printf("reconstruction error at the end of the %.1f s blackout: %.3e px, depths %.3e m\n",
                blackout, largest_difference(seen, truth), largest_difference(depths, true_depths));
    Features held_seen{};
    Depths held_depths{};
    held.features(held_seen);
    held.depths(held_depths);
    std::printf("  (fed the velocities as held over each period: %.3e px, depths %.3e m)\n",
                largest_difference(held_seen, truth), largest_difference(held_depths, true_depths));
    const double final_error = largest_difference(truth, goal) / kFocal;
    std::printf("final error after %.1f s, %.1f s of them without image: %.3e (%.3e px, ViSP's "
                "projection)\n",
                kSteps * dt, blackout, final_error, final_error * kFocal);
    if (converged_at >= 0.0)
      std::printf("the true error fell under %.0e at t = %.2f s\n", kTolerance, converged_at);
    if (!(final_error < kTolerance)) {
      std::fprintf(stderr, "the task did not converge\n");
      return 1;
    }
    std::printf("vpServo reached the goal on reconstructed features\n");
  } catch (const vpException& e) {
    std::fprintf(stderr, "ViSP: %s\n", e.getStringMessage().c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
