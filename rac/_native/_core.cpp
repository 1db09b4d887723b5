// rac's optional native controller step: the adaptive law of eq. (18), eq. (20), eq. (22),
// eq. (23) with the references of eq. (27), eq. (28), eq. (29), for the built-in tasks,
// paths, objectives and weightings. It is given plain data only (CoreParams, by name: a model as
// arrays, the parts' kinds and numbers); rac/controllers/adaptive/native.py fills it from the
// parts' own descriptions (their native_spec()) and decides what the core can take.
//
// Pinocchio's headers give the kinematics, Jacobians and log3/Jlog3; ABA and CRBA come from the pin
// wheel's libpinocchio_default, the regressor from _regressor.cpp (CMakeLists.txt). The regressor Y is
// never formed: with x = (q̇ + v)/2, y = (q̇ - v)/2
// (the polarisation identity of rac/robot/regressor.py), one forward pass carries both velocity
// sets (and ψ = 2 v_y, the motion produced by the joint rates s = q̇ - v); per body, with the
// inertia I(θ_i) linear in the body's ten standard parameters,
//   f_i = I(θ_i) (a_x - a_y) + v_x ×* I(θ_i) v_x - v_y ×* I(θ_i) v_y      (= Φ_i θ_i)
//   (Yᵀ s)_i = Φ_iᵀ ψ_i = ∂(ψ_iᵀ f_i)/∂θ_i
// and a backward pass accumulates Y θ = Σ Sᵀ f (tests/test_native.py checks both against
// the Python path, whose Y comes from pinocchio.computeJointTorqueRegressor). Errors are returned as codes that the Python
// side turns into rac's exceptions.
//
// Sizes: the task part (error, (J Jᵀ)⁻¹, references) is templated on the task dimension so that
// Eigen unrolls it; the joint-space part on the number of joints, bounded (n <= NMAX: fixed-size
// matrices) or not (CoreT<Eigen::Dynamic>, any n); the vectors of step, rates and closed_loop are
// read through NumPy's C API.
// The plant (NativePlant, bound as Plant): rac.sim.PinocchioPlant's ABA with friction and a
// disturbance given as data, and its RK4 sub-steps in the order of rac.sim.integrate.rk4_steps
// (rac.sim.native_plant uses it); Core.step_advance is the step followed by the sub-steps, the
// sampled loop's fused sample (AdaptiveController.closed_loop_step).
// closed_loop (AdaptiveController.closed_loop_rhs) is the continuous simulator's right-hand side in
// one call: rates' τ and θ̂̇ and a rigid-body plant's q̈ by ABA (NativePlant, set_plant), as the
// Python path computes them (tests/test_native_rhs.py checks it bit for bit against pin.aba).
#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

// The step's vectors are read through NumPy's C API: a few flag tests per argument, where
// nanobind's ndarray caster costs ~1000 instructions each (a quarter of a Panda step).
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <numpy/arrayobject.h>

#include <pinocchio/multibody.hpp>
#include <pinocchio/spatial.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/aba.hpp>

#ifndef RAC_SOURCE_HASH  // set by CMakeLists.txt: the digest of this file, checked at import
#define RAC_SOURCE_HASH ""
#endif

// Built by CMakeLists.txt against the pin wheel's libpinocchio_default, with
// PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION: Pinocchio's headers then declare its algorithms for
// Eigen::Ref (or VectorXd) arguments extern, compiled in that library. These overloads send this
// file's calls with Eigen::Map arguments there too, instead of instantiating aba, crba and the
// regressor here (minutes of compile time); overload resolution prefers them to the templates.
// The regressor, declared inline by Pinocchio (so compiled wherever it is called), is compiled
// in _regressor.cpp, beside this file.
#ifdef PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
namespace rac_native {
Eigen::MatrixXd& joint_torque_regressor(const pinocchio::Model& model, pinocchio::Data& data,
                                        const Eigen::Map<const Eigen::VectorXd>& q, const Eigen::VectorXd& v,
                                        const Eigen::VectorXd& a);  // _regressor.cpp
}  // namespace rac_native
namespace pinocchio {
typedef Eigen::Ref<const context::VectorXs> RacRefV;
typedef Eigen::MatrixBase<Eigen::Map<const context::VectorXs>> RacMapArg;
inline const context::VectorXs& aba(const Model& model, Data& data, const RacMapArg& q, const RacMapArg& v,
                                    const Eigen::MatrixBase<context::VectorXs>& tau, const Convention convention) {
  return aba<context::Scalar, context::Options, JointCollectionDefaultTpl, RacRefV, RacRefV, RacRefV>(
      model, data, RacRefV(q.derived()), RacRefV(v.derived()), RacRefV(tau.derived()), convention);
}
inline const context::MatrixXs& crba(const Model& model, Data& data, const RacMapArg& q,
                                     const Convention convention = Convention::LOCAL) {
  return crba<context::Scalar, context::Options, JointCollectionDefaultTpl, RacRefV>(model, data,
                                                                                     RacRefV(q.derived()), convention);
}
inline context::MatrixXs& computeJointTorqueRegressor(const Model& model, Data& data, const RacMapArg& q,
                                                      const Eigen::MatrixBase<context::VectorXs>& v,
                                                      const Eigen::MatrixBase<context::VectorXs>& a) {
  return rac_native::joint_torque_regressor(model, data, q.derived(), v.derived(), a.derived());
}
}  // namespace pinocchio
#endif

// The extension calls the installed pin's libpinocchio_default (CMakeLists.txt: an rpath into
// site-packages/cmeel.prefix/lib); another Pinocchio version than the one compiled against may
// lay out Model and Data otherwise, so the import is refused (ImportError) until a rebuild.
#ifdef RAC_PINOCCHIO_VERSION
static void rac_check_pinocchio_version() {
  namespace nb = nanobind;
  const nb::str installed(nb::module_::import_("pinocchio").attr("__version__"));
  if (std::strcmp(installed.c_str(), RAC_PINOCCHIO_VERSION) != 0)
    throw nb::import_error((std::string("built against Pinocchio " RAC_PINOCCHIO_VERSION ", but pinocchio ") +
                            installed.c_str() + " is installed").c_str());
}
#else
static void rac_check_pinocchio_version() {}  // header-only build: nothing of Pinocchio's is linked
#endif

namespace nb = nanobind;
namespace pin = pinocchio;
using Eigen::MatrixXd;
using Eigen::VectorXd;
using Eigen::VectorXi;
typedef Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 6, 1> VecM;
typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 6, 6> MatM;
typedef Eigen::Matrix<double, 6, 10> Mat610;
// Joint-space sizes. The fixed-size path (n <= NMAX) bounds them at compile time so that Eigen
// inlines the small products (no allocation, no kernel dispatch); the dynamic-size path is the same
// code with Eigen's dynamic sizes (CoreT<Eigen::Dynamic>), for any n (rac._native.FIXED_MAX_JOINTS).
constexpr int NMAX = 16;
template <int NM>
struct JointSizes {
  typedef Eigen::Matrix<double, Eigen::Dynamic, 1, 0, NM, 1> VecN;
  typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, NM, NM> MatNN;
};

// θ-coefficients of the bilinear form uᵀ I(θ) w of a spatial inertia with Pinocchio's dynamic
// parameters θ = (m, h = m c, Ixx, Ixy, Iyy, Ixz, Iyz, Izz) about the body frame origin:
// I w = [m w_l - h × w_a ; h × w_l + Ī w_a], so uᵀ I w = m u_l·w_l + h·(u_l × w_a + w_l × u_a) + u_aᵀ Ī w_a.
static inline void add_coef(double k, const pin::Motion& u, const pin::Motion& w, double* out) {
  const Eigen::Vector3d ul = u.linear(), ua = u.angular(), wl = w.linear(), wa = w.angular();
  Eigen::Vector3d h = ul.cross(wa) + wl.cross(ua);
  out[0] += k * ul.dot(wl);
  out[1] += k * h[0];
  out[2] += k * h[1];
  out[3] += k * h[2];
  out[4] += k * ua[0] * wa[0];
  out[5] += k * (ua[0] * wa[1] + ua[1] * wa[0]);
  out[6] += k * ua[1] * wa[1];
  out[7] += k * (ua[0] * wa[2] + ua[2] * wa[0]);
  out[8] += k * (ua[1] * wa[2] + ua[2] * wa[1]);
  out[9] += k * ua[2] * wa[2];
}

// I(θ) w = [m w_l - h × w_a ; h × w_l + Ī w_a], linear in θ (no division by m: a base-parameter
// θ may have m = 0 with h ≠ 0, which pinocchio::Inertia's lever form cannot hold).
static inline pin::Force inertia_apply(const double* th, const pin::Motion& w) {
  const Eigen::Vector3d wl = w.linear(), wa = w.angular();
  const Eigen::Vector3d h(th[1], th[2], th[3]);
  const Eigen::Vector3d Iw(th[4] * wa[0] + th[5] * wa[1] + th[7] * wa[2], th[5] * wa[0] + th[6] * wa[1] + th[8] * wa[2],
                           th[7] * wa[0] + th[8] * wa[1] + th[9] * wa[2]);
  return pin::Force(th[0] * wl - h.cross(wa), h.cross(wl) + Iw);
}

// Sizes of the task part for a task of dimension M (Dynamic: any m ≤ 6) on NM joints at most.
template <int M, int NM>
struct Dims {
  static constexpr int MX = M == Eigen::Dynamic ? 6 : M;
  typedef Eigen::Matrix<double, M, 1, 0, MX, 1> Vec;
  typedef Eigen::Matrix<double, M, M, 0, MX, MX> Mat;
  typedef Eigen::Matrix<double, M, Eigen::Dynamic, M == 1 ? Eigen::RowMajor : Eigen::ColMajor, MX, NM> JMat;
};

// A = G⁻¹ and tr = trace(A) of a symmetric G (k ≤ 6) by Cholesky, G = L Lᵀ, A = L⁻ᵀ L⁻¹ (only
// G's lower triangle is read). False, with A and tr untouched, when a pivot is not > 0: G is then
// not numerically positive definite and the caller decides with a pivoting LU.
template <class Mat>
static inline bool chol_inverse(const Mat& G, Mat& A, double& tr) {
  const int k = Mat::RowsAtCompileTime > 0 ? int(Mat::RowsAtCompileTime) : int(G.rows());
  double L[6][6], W[6][6];
  for (int j = 0; j < k; ++j) {
    double d = G(j, j);
    for (int p = 0; p < j; ++p) d -= L[j][p] * L[j][p];
    if (!(d > 0.0)) return false;  // also a NaN
    const double ljj = std::sqrt(d), inv = 1.0 / ljj;
    L[j][j] = ljj;
    for (int i = j + 1; i < k; ++i) {
      double x = G(i, j);
      for (int p = 0; p < j; ++p) x -= L[i][p] * L[j][p];
      L[i][j] = x * inv;
    }
  }
  for (int j = 0; j < k; ++j) {  // W = L⁻¹, lower triangular
    W[j][j] = 1.0 / L[j][j];
    for (int i = j + 1; i < k; ++i) {
      double x = 0.0;
      for (int p = j; p < i; ++p) x -= L[i][p] * W[p][j];
      W[i][j] = x / L[i][i];
    }
  }
  A.resize(k, k);
  double trace = 0.0;
  for (int i = 0; i < k; ++i)
    for (int j = 0; j <= i; ++j) {  // (Wᵀ W)_ij = Σ_{p ≥ i} W_pi W_pj for j ≤ i
      double x = 0.0;
      for (int p = i; p < k; ++p) x += W[p][i] * W[p][j];
      A(i, j) = x;
      A(j, i) = x;
      if (i == j) trace += x;
    }
  tr = trace;
  return true;
}

// What step, rates and closed_loop return; exported as _core.Code and mirrored, name for name, by
// rac._native.Code (tests/test_native.py checks the two against this line's text).
enum Code { OK = 0, SHAPE = 1, NONFINITE = 2, TOO_LARGE = 3, BAD_DT = 4, SINGULAR = 5, BAD_TORQUE = 6,
            BAD_THETA = 7, BAD_INPUT = 8, EFFORT = 9 };
enum JointType { RX = 0, RY, RZ, PX, PY, PZ, RU, PU };
// The built-in parts the core implements (CoreParams.task, .path, .weighting; exported by name).
// Python names: the lower-case tails (rows, pose; circle, fixed, minimum_jerk, fixed_pose; constant, ...).
enum TaskKind { TASK_ROWS = 0, TASK_POSE = 1 };  // position rows row0 .. row0 + dim - 1 of the frame; the 6-D pose
enum PathKind { PATH_CIRCLE = 1, PATH_FIXED = 2, PATH_MINIMUM_JERK = 3, PATH_FIXED_POSE = 4 };
enum WeightKind { W_CONSTANT = 0, W_POWER = 1, W_EXPONENTIAL = 2, W_PAPER = 3 };

// A fixed-base Pinocchio model as plain arrays (rac._native.model_arrays): one revolute or prismatic
// joint per body, in model order.
struct ModelArrays {
  VectorXi joint_types;       // (n) JointType codes
  MatrixXd joint_axes;        // (n, 3) joint axes (the unaligned joints'; the aligned ones' unit axis)
  VectorXi joint_parents;     // (n) parent joint index (0: the universe)
  MatrixXd joint_placements;  // (n, 12) placement in the parent joint: R row by row (9), translation (3)
  VectorXd gravity;           // (3) linear gravity, m/s²
  MatrixXd inertias;          // (n, 10) mass, lever (3), inertia about the centre of mass (xx, yx, yy, zx, zy, zz)
  VectorXd armature;          // (n) rotor inertia, added to M's diagonal
};

// Everything the core needs, by name (rac.controllers.adaptive.native fills it from the controller's
// parts' native_spec() descriptions), instead of positional constructor arguments.
struct CoreParams {
  ModelArrays model;  // the controller's model (D̂ = M(q) of the implicit update from its inertias)
  // the task: its frame (a parent joint and a placement in it, 12 as joint_placements) and rows
  TaskKind task = TASK_ROWS;
  int frame_parent = 0;
  VectorXd frame_placement;
  int row0 = 0, dim = 0;  // the task's rows of the frame's world-aligned Jacobian (dim 6 for the pose)
  // the desired path x_d(t): circle (centre, u, w (k each), radius, ω, phase), fixed (x (k)),
  // minimum_jerk (start, goal (k each), duration), fixed_pose (R row by row (9), translation (3))
  PathKind path = PATH_FIXED;
  VectorXd path_params;
  // w_t: constant (c), power (α), exponential (b), paper (b, c, k_exp, k_pow); saturated: min(w_t, w_max)
  WeightKind weighting = W_CONSTANT;
  VectorXd weighting_params;
  bool saturated = false;
  double w_max = 0;
  // H(q) = ½ (q - q_C)ᵀ M (q - q_C) (eq. (52)) as λ M and q_C, or none (H = 0)
  bool quadratic = false;
  MatrixXd lam_M;
  VectorXd center;
  // gains and the law's constants (eq. (9), eq. (18), eq. (22), eq. (23))
  double gamma = 1, lam = 1, min_singular_value = 1e-4, theta_bar = INFINITY, sigma0 = 0, sigma_width = 0;
  bool adapt = true;
  MatrixXd K_r, Gamma_inv;
  MatrixXd embedding;  // E (10 n, p): Y = Y_std E
  VectorXd effort;     // (n) |τ_i| limits for the warning (inf where none); empty: none
  bool dynamic_size = false;  // the dynamic-size path even for n <= NMAX (tests, rac bench)
};

// Joint i (a type code of JointType) of a model built from rac._native.model_arrays.
static void add_joint(pin::Model& model, int type, const Eigen::Vector3d& ax, int par, const pin::SE3& M, int i) {
  pin::JointIndex jid;
  const std::string name = "j" + std::to_string(i);
  switch (type) {
    case RX: jid = model.addJoint(par, pin::JointModelRX(), M, name); break;
    case RY: jid = model.addJoint(par, pin::JointModelRY(), M, name); break;
    case RZ: jid = model.addJoint(par, pin::JointModelRZ(), M, name); break;
    case PX: jid = model.addJoint(par, pin::JointModelPX(), M, name); break;
    case PY: jid = model.addJoint(par, pin::JointModelPY(), M, name); break;
    case PZ: jid = model.addJoint(par, pin::JointModelPZ(), M, name); break;
    case RU: jid = model.addJoint(par, pin::JointModelRevoluteUnaligned(ax), M, name); break;
    case PU: jid = model.addJoint(par, pin::JointModelPrismaticUnaligned(ax), M, name); break;
    default: throw std::invalid_argument("unsupported joint type code");
  }
  if ((int)jid != i + 1 || model.joints[jid].idx_v() != i) throw std::invalid_argument("joints must be in model order");
}

// ModelArrays of consistent sizes, or invalid_argument.
static void check_model(const ModelArrays& a) {
  const int n = (int)a.joint_types.size();
  if (a.joint_axes.rows() != n || a.joint_axes.cols() != 3 || a.joint_parents.size() != n ||
      a.joint_placements.rows() != n || a.joint_placements.cols() != 12 || a.gravity.size() != 3 ||
      a.inertias.rows() != n || a.inertias.cols() != 10 || a.armature.size() != n)
    throw std::invalid_argument("model arrays of the wrong sizes (joint_axes (n, 3), joint_placements (n, 12), "
                                "gravity (3), inertias (n, 10), armature (n))");
}

// One term of a plant's disturbance torque τ_d(t) (n), given as data (rac.sim.disturbances, whose
// __call__ computes the same numbers in the same order): constant (a: τ), sinusoid (a: offset,
// b: amplitude, c: ω = 2π f (rad/s), d: phase: τ_i = a_i + b_i sin(c_i t + d_i)), series (times (K),
// values (K, n): linear between the knots, held beyond them). A plant's disturbance is their sum.
enum DisturbanceKind { DIST_CONSTANT = 0, DIST_SINUSOID = 1, DIST_SERIES = 2 };
struct DisturbanceTerm {
  DisturbanceKind kind = DIST_CONSTANT;
  VectorXd a, b, c, d;
  VectorXd times;
  MatrixXd values;
  // adds τ_d(t) of this term to out (n), or sets it (first term), as TorqueSum does in Python
  void eval(double t, double* out, bool first) const {
    const int n = (int)(kind == DIST_SERIES ? values.cols() : a.size());
    auto put = [&](int i, double x) { out[i] = first ? x : out[i] + x; };
    if (kind == DIST_CONSTANT) {
      for (int i = 0; i < n; ++i) put(i, a[i]);
    } else if (kind == DIST_SINUSOID) {
      for (int i = 0; i < n; ++i) put(i, a[i] + b[i] * std::sin(c[i] * t + d[i]));
    } else {
      const int K = (int)times.size();
      const int k = (int)(std::upper_bound(times.data(), times.data() + K, t) - times.data()) - 1;
      if (k < 0 || k >= K - 1) {  // held at the first or the last knot (also t = NaN: the last, as searchsorted)
        const int j = k < 0 ? 0 : K - 1;
        for (int i = 0; i < n; ++i) put(i, values(j, i));
      } else {
        const double w = (t - times[k]) / (times[k + 1] - times[k]);
        for (int i = 0; i < n; ++i) put(i, values(k, i) + w * (values(k + 1, i) - values(k, i)));
      }
    }
  }
};

// The simulated arm of rac.sim.PinocchioPlant: its own model (true inertias with the payload,
// armature), q̈ = ABA(model, q, q̇, τ - F_v q̇ + τ_d(t)) as pin.aba computes it, and advance(): the
// plant's classical RK4 sub-steps under τ held, in the order of rac.sim.integrate.rk4_steps, so the
// numbers are the Python path's (tests/test_native_plant.py). The friction F_v is passed with each
// call (the plant's array, read where it is); the disturbance is set once (set_disturbance).
struct NativePlant {
  pin::Model model;
  pin::Data data;
  VectorXd friction, u, dist;
  std::vector<DisturbanceTerm> terms;
  VectorXd z, zs, k1, k2, k3, k4;  // RK4's state (q, q̇) and stages
  int n = 0;
  NativePlant(const ModelArrays& arm, const VectorXd& friction_) {
    const VectorXi& types = arm.joint_types;
    const MatrixXd &axes = arm.joint_axes, &placements = arm.joint_placements, &inertias = arm.inertias;
    const VectorXi& parents = arm.joint_parents;
    const VectorXd &gravity = arm.gravity, &armature = arm.armature;
    n = (int)types.size();
    check_model(arm);
    if (friction_.size() != n) throw std::invalid_argument("the plant's friction must have n entries");
    for (int i = 0; i < n; ++i) {
      const VectorXd pl = placements.row(i).transpose();
      const double* r = pl.data();
      Eigen::Matrix3d R;
      R << r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8];
      add_joint(model, types[i], axes.row(i).transpose(), parents[i], pin::SE3(R, Eigen::Vector3d(r[9], r[10], r[11])), i);
      // (mass, lever, rotational inertia about the centre of mass) as the Python model holds them;
      // the inertia as Symmetric3 stores it, (xx, yx, yy, zx, zy, zz)
      const VectorXd zr = inertias.row(i).transpose();
      pin::Symmetric3::Vector6 I6;
      I6 << zr[4], zr[5], zr[6], zr[7], zr[8], zr[9];
      model.inertias[i + 1] = pin::Inertia(zr[0], Eigen::Vector3d(zr[1], zr[2], zr[3]), pin::Symmetric3(I6));
    }
    model.gravity = pin::Motion(gravity, Eigen::Vector3d::Zero());
    model.armature = armature;
    data = pin::Data(model);
    friction = friction_;
    u = dist = VectorXd::Zero(n);
    z = zs = k1 = k2 = k3 = k4 = VectorXd::Zero(2 * n);
  }
  void set_disturbance(const std::vector<DisturbanceTerm>& ts) {
    for (const DisturbanceTerm& d : ts) {
      const bool series = d.kind == DIST_SERIES;
      const bool ok = series ? (d.values.cols() == n && d.times.size() >= 1 && d.values.rows() == d.times.size())
                             : (d.a.size() == n && (d.kind == DIST_CONSTANT ||
                                                    (d.b.size() == n && d.c.size() == n && d.d.size() == n)));
      if (!ok) throw std::invalid_argument("a disturbance term of the wrong sizes for the plant's n joints");
    }
    terms = ts;
  }
  // q̈ into qdd (n), by ABA under τ - F_v q̇ (F_v: fr), as rac.robot.dynamics.RigidBodyDynamics
  void acceleration(const double* q, const double* qd, const double* tau, double* qdd, const double* fr) {
    Eigen::Map<const VectorXd> Q(q, n), QD(qd, n);
    for (int i = 0; i < n; ++i) u[i] = tau[i] - fr[i] * qd[i];
    pin::aba(model, data, Q, QD, u, pin::Convention::LOCAL);
    Eigen::Map<VectorXd>(qdd, n) = data.ddq;
  }
  void acceleration(const double* q, const double* qd, const double* tau, double* qdd) {
    acceleration(q, qd, tau, qdd, friction.data());
  }
  // ż = (q̇, q̈) at time s (PinocchioPlant._acceleration: u = τ - F_v q̇, then u + τ_d(s))
  void rhs(double s, const double* zp, const double* tau, const double* fr, double* out) {
    const double *q = zp, *qd = zp + n;
    for (int i = 0; i < n; ++i) u[i] = tau[i] - fr[i] * qd[i];
    if (!terms.empty()) {
      for (size_t j = 0; j < terms.size(); ++j) terms[j].eval(s, dist.data(), j == 0);
      for (int i = 0; i < n; ++i) u[i] = u[i] + dist[i];
    }
    Eigen::Map<const VectorXd> Q(q, n), QD(qd, n);
    pin::aba(model, data, Q, QD, u, pin::Convention::LOCAL);
    for (int i = 0; i < n; ++i) out[i] = qd[i];
    Eigen::Map<VectorXd>(out + n, n) = data.ddq;
  }
  // (q, q̇) at t + dt: `substeps` classical RK4 steps under τ held (rk4_steps, operation for operation)
  void advance(double t0, const double* q, const double* qd, const double* tau, const double* fr, double dt,
               int substeps, double* q_out, double* qd_out) {
    const int m = 2 * n;
    for (int i = 0; i < n; ++i) {
      z[i] = q[i];
      z[n + i] = qd[i];
    }
    const double t1 = t0 + dt, h = (t1 - t0) / substeps, h2 = h / 2, h6 = h / 6;
    double t = t0;
    double *zp = z.data(), *sp = zs.data(), *a = k1.data(), *b = k2.data(), *c = k3.data(), *d = k4.data();
    for (int k = 0; k < substeps; ++k) {
      rhs(t, zp, tau, fr, a);
      for (int i = 0; i < m; ++i) sp[i] = zp[i] + h2 * a[i];
      rhs(t + h2, sp, tau, fr, b);
      for (int i = 0; i < m; ++i) sp[i] = zp[i] + h2 * b[i];
      rhs(t + h2, sp, tau, fr, c);
      for (int i = 0; i < m; ++i) sp[i] = zp[i] + h * c[i];
      rhs(t + h, sp, tau, fr, d);
      for (int i = 0; i < m; ++i) zp[i] = zp[i] + h6 * (((a[i] + 2 * b[i]) + 2 * c[i]) + d[i]);
      t = t0 + (k + 1) * h;
    }
    for (int i = 0; i < n; ++i) {
      q_out[i] = zp[i];
      qd_out[i] = zp[n + i];
    }
  }
};

// The core of one controller, for at most NM joints (Eigen::Dynamic: any number); Core below holds
// one of the two instantiations and the bindings dispatch to it.
template <int NM>
struct CoreT {
  typedef typename JointSizes<NM>::VecN VecN;
  typedef typename JointSizes<NM>::MatNN MatNN;
  pin::Model model;
  pin::Data data;
  pin::FrameIndex fid = 0;
  int n = 0, p = 0, m = 0, row0 = 0, task_kind = TASK_ROWS;  // TaskKind
  std::vector<pin::Motion> S;
  std::vector<int> parent;
  // path: a PathKind
  int traj_kind = PATH_FIXED, kdim = 0;
  VectorXd tp;
  pin::SE3 target;
  // weighting: a WeightKind; optional cap
  int w_kind = W_CONSTANT;
  VectorXd wp;
  bool w_sat = false;
  double w_max = 0;
  // objective, gains
  bool quad = false;
  MatNN lamM;
  VecN center;
  double gamma = 1, lam = 1, msv = 1e-4, theta_bar = INFINITY, sigma0 = 0, sigma_width = 0;
  bool adapt = true;
  MatNN Kr;
  MatrixXd negGi;
  VectorXd negGi_d;
  bool gi_diag = false;
  // θ in the standard layout: θ_std = E θ (a column selection or dense)
  MatrixXd E;
  bool selection = false;
  VectorXi idx;
  // work arrays
  pin::Data::Matrix6x J6, dJ6;
  VectorXd th_std, g_std, g;
  VecN lg, lhqd, v, vdot, a, s, xv, yv, tau_w;
  std::vector<pin::Motion> vx, ax, vy;  // ax holds a_x - a_y
  std::vector<pin::Force> f;
  // the implicit update (rac/controllers/adaptation.py): Y formed by Pinocchio's regressor
  pin::Model model_ng;  // the same joints without gravity (the polarisation's second call)
  pin::Data data_ng;
  MatrixXd Ystd, Yp, PYt;
  VectorXd zero_n, dth;
  bool has_inertias = false;  // model.inertias set (by the constructor): D̂ = M(q) by CRBA here
  pin::Data data_m;
  // last evaluation's signals
  VecM xdes, xpos, xd, xdd, e, edot;
  double w = 1, wr = 0, sigma = 0, smin = 0;
  // the last step's state and signals, for its full output read later
  double last_t = 0;
  VectorXd last_q, last_qd, last_th;
  VectorXd effort;  // |τ_i| limits (inf where the model has none), for the warning
  struct Signals {
    VecM xpos, xdes, e, edot;
    VecN v, vdot, a, s, tau;
    VectorXd thd;
    double w = 1, wr = 0, sigma = 0;
  } step_sig;
  // copies the current signals into g (allocation-free once g has its sizes)
  void snapshot(Signals& g, const double* tau, const double* thd) const {
    g.xpos = xpos; g.xdes = xdes; g.e = e; g.edot = edot; g.v = v; g.vdot = vdot; g.a = a; g.s = s;
    g.tau = Eigen::Map<const VectorXd>(tau, n);
    g.thd = Eigen::Map<const VectorXd>(thd, p);
    g.w = w; g.wr = wr; g.sigma = sigma;
  }

  explicit CoreT(const CoreParams& P) {
    check_model(P.model);
    const VectorXi& types = P.model.joint_types;
    const MatrixXd &axes = P.model.joint_axes, &placements = P.model.joint_placements;
    const VectorXi& parents = P.model.joint_parents;
    n = (int)types.size();
    if (NM != Eigen::Dynamic && n > NM) throw std::invalid_argument("too many joints for the fixed-size path");
    auto se3 = [](const double* r) {
      Eigen::Matrix3d R;
      R << r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8];
      return pin::SE3(R, Eigen::Vector3d(r[9], r[10], r[11]));
    };
    S.resize(n + 1);
    parent.resize(n + 1);
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d ax = axes.row(i).transpose();
      VectorXd pl = placements.row(i).transpose();
      pin::SE3 M = se3(pl.data());
      int par = parents[i];
      add_joint(model, types[i], ax, par, M, i);
      bool prismatic = types[i] >= PX && types[i] <= PZ ? true : types[i] == PU;
      S[i + 1] = prismatic ? pin::Motion(ax, Eigen::Vector3d::Zero()) : pin::Motion(Eigen::Vector3d::Zero(), ax);
      parent[i + 1] = par;
    }
    if (P.frame_placement.size() != 12) throw std::invalid_argument("frame_placement must have 12 entries");
    fid = model.addFrame(pin::Frame("task", P.frame_parent, se3(P.frame_placement.data()), pin::OP_FRAME));
    model.gravity = pin::Motion(P.model.gravity, Eigen::Vector3d::Zero());
    data = pin::Data(model);
    model_ng = model;
    model_ng.gravity.setZero();
    data_ng = pin::Data(model_ng);
    task_kind = (int)P.task;
    row0 = P.row0;
    m = P.dim;
    if (P.task == TASK_POSE ? (m != 6 || row0 != 0) : (m < 1 || row0 < 0 || row0 + m > 3))
      throw std::invalid_argument("a position task's rows must lie within the frame's 3 translations, a pose's be all 6");
    traj_kind = (int)P.path;
    tp = P.path_params;
    kdim = task_kind == TASK_POSE ? 3 : m;
    const int n_tp[] = {0, 3 * kdim + 3, kdim, 2 * kdim + 1, 12};
    if (traj_kind < PATH_CIRCLE || traj_kind > PATH_FIXED_POSE || tp.size() != n_tp[traj_kind])
      throw std::invalid_argument("path_params of the wrong size for the path and the task");
    if ((traj_kind == PATH_FIXED_POSE) != (task_kind == TASK_POSE))
      throw std::invalid_argument("a pose task takes a fixed_pose path, and only it");
    if (traj_kind == PATH_FIXED_POSE) target = se3(tp.data());
    w_kind = (int)P.weighting;
    wp = P.weighting_params;
    if (wp.size() != 4) throw std::invalid_argument("weighting_params must have 4 entries (unused ones 0)");
    w_sat = P.saturated;
    w_max = P.w_max;
    quad = P.quadratic;
    lamM = quad ? P.lam_M : MatrixXd(MatrixXd::Zero(n, n));
    center = quad ? P.center : VectorXd(VectorXd::Zero(n));
    if (lamM.rows() != n || lamM.cols() != n || center.size() != n)
      throw std::invalid_argument("lam_M must be (n, n) and center (n)");
    gamma = P.gamma;
    lam = P.lam;
    msv = P.min_singular_value;
    if (P.K_r.rows() != n || P.K_r.cols() != n) throw std::invalid_argument("K_r must be (n, n)");
    Kr = P.K_r;
    E = P.embedding;
    p = (int)E.cols();
    if ((int)E.rows() != 10 * n) throw std::invalid_argument("embedding must have 10 n rows");
    if (P.Gamma_inv.rows() != p || P.Gamma_inv.cols() != p) throw std::invalid_argument("Gamma_inv must be (p, p)");
    negGi = -P.Gamma_inv;
    negGi_d = negGi.diagonal();
    gi_diag = (negGi - MatrixXd(negGi_d.asDiagonal())).cwiseAbs().maxCoeff() == 0.0;
    theta_bar = P.theta_bar;
    sigma0 = P.sigma0;
    sigma_width = P.sigma_width;
    adapt = P.adapt;

    selection = true;
    idx.resize(p);
    for (int j = 0; j < p && selection; ++j) {
      int ones = 0, nz = 0, at = -1;
      for (int r = 0; r < E.rows(); ++r)
        if (E(r, j) != 0.0) { ++nz; if (E(r, j) == 1.0) { ++ones; at = r; } }
      if (nz != 1 || ones != 1) selection = false; else idx[j] = at;
    }
    J6 = pin::Data::Matrix6x::Zero(6, n);
    dJ6 = pin::Data::Matrix6x::Zero(6, n);
    th_std = VectorXd::Zero(10 * n);
    g_std = VectorXd::Zero(10 * n);
    g = VectorXd::Zero(p);
    Ystd = MatrixXd::Zero(n, 10 * n);
    Yp = MatrixXd::Zero(n, p);
    PYt = MatrixXd::Zero(p, n);
    zero_n = VectorXd::Zero(n);
    dth = VectorXd::Zero(p);
    for (VecN* z : {&lg, &lhqd, &v, &vdot, &a, &s, &xv, &yv, &tau_w}) *z = VecN::Zero(n);
    step_sig.thd = VectorXd::Zero(p);
    vx.assign(n + 1, pin::Motion::Zero());
    ax = vy = vx;
    f.assign(n + 1, pin::Force::Zero());
    last_q = last_qd = VectorXd::Zero(n);
    effort = VectorXd::Constant(n, INFINITY);
    if (P.effort.size() == n) effort = P.effort;
    else if (P.effort.size() != 0) throw std::invalid_argument("effort must have n entries (or none)");
    last_th = VectorXd::Zero(p);
    set_inertias(P.model.inertias, P.model.armature);  // D̂ = M(q) of the implicit update
    ax[0] = -model.gravity;
  }

  void sample(double t) {
    int k = kdim;
    xdes.resize(kdim);
    xd.setZero(m);
    xdd.setZero(m);
    if (traj_kind == PATH_CIRCLE) {  // Circle: c, u, w (k each), radius, omega, phase
      double r = tp[3 * k], om = tp[3 * k + 1], ph = tp[3 * k + 2] + om * t;
      double cs = std::cos(ph), sn = std::sin(ph);
      for (int i = 0; i < k; ++i) {
        double ui = tp[k + i], wi = tp[2 * k + i], radial = cs * ui + sn * wi;
        xdes[i] = tp[i] + r * radial;
        xd[i] = r * om * (cs * wi - sn * ui);
        xdd[i] = -r * om * om * radial;
      }
    } else if (traj_kind == PATH_FIXED) {  // Fixed position
      for (int i = 0; i < k; ++i) xdes[i] = tp[i];
    } else if (traj_kind == PATH_MINIMUM_JERK) {  // MinimumJerk: p0, p1 (k each), duration
      double T = tp[2 * k], sc = std::min(std::max(t / T, 0.0), 1.0);
      bool inside = 0.0 < t && t < T;
      double s2 = sc * sc, s3 = s2 * sc, s4 = s3 * sc, s5 = s4 * sc;
      double fv = 10 * s3 - 15 * s4 + 6 * s5;
      double fd = inside ? (30 * s2 - 60 * s3 + 30 * s4) / T : 0.0;
      double fdd = inside ? (60 * sc - 180 * s2 + 120 * s3) / (T * T) : 0.0;
      for (int i = 0; i < k; ++i) {
        double d = tp[k + i] - tp[i];
        xdes[i] = tp[i] + fv * d;
        xd[i] = fd * d;
        xdd[i] = fdd * d;
      }
    } else {  // Fixed pose
      xdes = target.translation();
    }
  }

  double base_w(double t, double& ratio) const {
    switch (w_kind) {
      case W_CONSTANT: ratio = 0.0; return wp[0];
      case W_POWER: ratio = (1.0 + wp[0]) / (t + 1.0); return std::pow(t + 1.0, 1.0 + wp[0]);
      case W_EXPONENTIAL: ratio = wp[0]; return std::exp(wp[0] * t);
      default: {  // W_PAPER
        double b = wp[0], c = wp[1], ke = wp[2], kp = wp[3];
        double inv = ke * std::exp(-b * t) + kp * std::pow(t + 1.0, -c);
        double dinv = -b * ke * std::exp(-b * t) - c * kp * std::pow(t + 1.0, -c - 1.0);
        ratio = -dinv / inv;
        return 1.0 / inv;
      }
    }
  }

  double sigma_of(const double* th) const {
    if (sigma0 == 0.0) return 0.0;
    double nsq = 0;
    for (int i = 0; i < p; ++i) nsq += th[i] * th[i];
    double tb = theta_bar;
    if (sigma_width == 0.0) return nsq > tb * tb ? sigma0 : 0.0;
    double lo = (1.0 - sigma_width) * tb;
    if (nsq <= lo * lo) return 0.0;
    return sigma0 * std::min((std::sqrt(nsq) - lo) / (sigma_width * tb), 1.0);
  }

  // The task part of the step for a task of dimension M (1, 2, 3 position rows or the 6-D pose;
  // Dynamic for any other m ≤ 6): error, weighting, (J Jᵀ)⁻¹ with its singularity test, and the
  // references v, v̇, a and s. Fixed sizes let Eigen unroll the m×m algebra (no allocation, no
  // kernel dispatch); the products are coefficient-based (lazyProduct) for the same reason.
  template <int M>
  int task_refs(double t, const Eigen::Map<const VectorXd>& q, const Eigen::Map<const VectorXd>& qd,
                const pin::SE3& oMf) {
    typedef Dims<M, NM> D;
    typedef typename D::Vec Vec;
    typedef typename D::Mat Mat;
    const int mm = m;
    const typename D::JMat J = J6.middleRows(row0, mm), Jd = dJ6.middleRows(row0, mm);
    const Vec xd_ = xd, xdd_ = xdd;
    const Vec xdot = J.lazyProduct(qd);
    Vec e_, edot_;
    // task kinematics (eq. (1), eq. (2)) and error (eq. (8))
    auto position = [&]() {
      xpos = oMf.translation().segment(row0, mm);
      e_ = xpos - xdes;
      edot_ = xdot - xd_;
    };
    if constexpr (M == 6 || M == Eigen::Dynamic) {
      if (task_kind == TASK_POSE) {
        const Eigen::Matrix3d Em = oMf.rotation() * target.rotation().transpose();
        double theta;
        const Eigen::Vector3d lg3 = pin::log3(Em, theta);
        Eigen::Matrix3d Jl;
        pin::Jlog3(theta, lg3, Jl);  // = pin::Jlog3(Em, Jl), without computing log3 twice
        e_.resize(6);
        e_.template head<3>() = oMf.translation() - target.translation();
        e_.template tail<3>() = lg3;
        edot_ = xdot - xd_;
        edot_.template tail<3>() = Jl * (Em.transpose() * xdot.template tail<3>() - xd_.template tail<3>());
        xpos = oMf.translation();
      } else {
        position();
      }
    } else {
      position();
    }
    e = e_;
    edot = edot_;
    // objective and weighting
    if (quad) {
      tau_w = q - center;
      lg = lamM.lazyProduct(tau_w);
      lhqd = lamM.lazyProduct(qd);
    }
    double rb;
    w = base_w(t, rb);
    wr = rb;
    if (w_sat) {
      if (w >= w_max) { w = w_max; wr = 0.0; }
    }
    // (J Jᵀ)⁻¹ with rac.task.redundancy's test: no inverse, or trace((J Jᵀ)⁻¹) σ² > 1
    const Mat JJt = J.lazyProduct(J.transpose());
    Mat A;
    double tr = INFINITY;
    bool ok;
    if constexpr (M != Eigen::Dynamic && M <= 3) {  // closed form, as rac.task.redundancy.gram_inverse
      ok = JJt.determinant() > 0;
      if (ok) {
        A = JJt.inverse();
        tr = A.trace();
      }
    } else {
      ok = chol_inverse(JJt, A, tr);
      if (!ok) {  // not numerically positive definite: a pivoting LU decides whether an inverse exists
        const MatM G = JJt;
        Eigen::FullPivLU<MatM> lu(G);
        ok = lu.isInvertible();
        if (ok) {
          A = lu.inverse();
          tr = A.trace();
        }
      }
    }
    if (!ok || !std::isfinite(tr) || tr <= 0 || tr * msv * msv > 1.0) {
      const MatM G = JJt;
      if (G.allFinite()) {
        Eigen::SelfAdjointEigenSolver<MatM> es(G, Eigen::EigenvaluesOnly);
        smin = std::sqrt(std::max(es.eigenvalues()[0], 0.0));
      } else {
        smin = NAN;
      }
      return SINGULAR;
    }
    // references: eq. (28), eq. (29), eq. (27) (rac.controllers.references.fused_references)
    const Vec u = xd_ - gamma * e_, ud = xdd_ - gamma * edot_;
    Vec b;
    if (quad) {
      const Vec Jlg = J.lazyProduct(lg);
      b = A.lazyProduct(u - Jlg);
      v = J.transpose().lazyProduct(b) + lg;
      vdot = Jd.transpose().lazyProduct(b) + lhqd;  // z
    } else {
      b = A.lazyProduct(u);
      v = J.transpose().lazyProduct(b);
      vdot = Jd.transpose().lazyProduct(b);
    }
    const Vec r = ud - Jd.lazyProduct(v) - J.lazyProduct(vdot);
    const Vec c = A.lazyProduct(r);
    vdot += J.transpose().lazyProduct(c);
    s = qd - v;
    a = vdot;
    if (wr != 0.0) a -= wr * s;
    return OK;
  }

  // τ into tau, θ̂̇ into thd. Returns a Code.
  int compute(double t, const double* q_, const double* qd_, const double* th_, double* tau_, double* thd_) {
    Eigen::Map<const VectorXd> q(q_, n), qd(qd_, n), th(th_, p);
    Eigen::Map<VectorXd> tau(tau_, n), thd(thd_, p);
    sample(t);
    pin::computeJointJacobiansTimeVariation(model, data, q, qd);
    const pin::SE3& oMf = pin::updateFramePlacement(model, data, fid);
    pin::getFrameJacobian(model, data, fid, pin::LOCAL_WORLD_ALIGNED, J6);
    pin::getFrameJacobianTimeVariation(model, data, fid, pin::LOCAL_WORLD_ALIGNED, dJ6);
    int code;
    if constexpr (NM == Eigen::Dynamic) {  // the dynamic-size path: the 3-D position task unrolled, the rest Dynamic
      code = m == 3 ? task_refs<3>(t, q, qd, oMf) : task_refs<Eigen::Dynamic>(t, q, qd, oMf);
    } else {
      switch (m) {
        case 1: code = task_refs<1>(t, q, qd, oMf); break;
        case 2: code = task_refs<2>(t, q, qd, oMf); break;
        case 3: code = task_refs<3>(t, q, qd, oMf); break;
        case 6: code = task_refs<6>(t, q, qd, oMf); break;
        default: code = task_refs<Eigen::Dynamic>(t, q, qd, oMf);
      }
    }
    if (code) return code;
    // Y θ and Yᵀ s without forming Y
    if (selection) {
      for (int j = 0; j < p; ++j) th_std[idx[j]] = th[j];
    } else {
      th_std.noalias() = E * th;
    }
    yv = 0.5 * s;
    xv = qd - yv;
    // data.v[i] is the body velocity from q̇ (computeJointJacobiansTimeVariation's forward pass), so
    // v_x = v_q̇ - v_y; the motion from the rates s is ψ = 2 v_y, hence (v_y × ψ) = 0 below.
    for (int i = 1; i <= n; ++i) {
      const pin::SE3& X = data.liMi[i];
      int pa = parent[i];
      const pin::Motion& Si = S[i];
      int k = i - 1;
      pin::Motion sy = Si * yv[k];
      vy[i] = X.actInv(vy[pa]) + sy;
      vx[i] = data.v[i] - vy[i];
      // Δa = a_x - a_y recursively (both accelerations are linear in their parent's)
      ax[i] = X.actInv(ax[pa]) + Si * a[k] + vx[i].cross(Si * xv[k]) - vy[i].cross(sy);
      // f_i = I Δa + v_x ×* (I v_x) - v_y ×* (I v_y), I from θ_i (eq. (16) by polarisation)
      const double* thk = th_std.data() + 10 * k;
      const pin::Motion& da = ax[i];
      f[i] = inertia_apply(thk, da) + vx[i].cross(inertia_apply(thk, vx[i])) - vy[i].cross(inertia_apply(thk, vy[i]));
      if (adapt) {  // ψᵀ f = 2 [v_yᵀ I Δa - (v_x × v_y)ᵀ I v_x], linear in θ_i: (Yᵀ s)_i
        double* gk = g_std.data() + 10 * k;
        for (int r = 0; r < 10; ++r) gk[r] = 0.0;
        add_coef(2.0, vy[i], da, gk);
        add_coef(-2.0, vx[i].cross(vy[i]), vx[i], gk);
      }
    }
    for (int i = n; i >= 1; --i) {
      tau_w[i - 1] = S[i].toVector().dot(f[i].toVector());
      if (parent[i] > 0) f[parent[i]] += data.liMi[i].act(f[i]);
    }
    tau = tau_w;
    tau -= Kr.lazyProduct(s);  // eq. (18)
    sigma = 0.0;
    if (adapt) {
      if (selection) {
        for (int j = 0; j < p; ++j) g[j] = g_std[idx[j]];
      } else {
        g.noalias() = E.transpose() * g_std;
      }
      g *= w * w;  // Yᵀ ρ w_t with ρ = w_t s (eq. (20))
      sigma = sigma_of(th_);
      if (sigma != 0.0) g += sigma * th;
      if (gi_diag) thd = negGi_d.cwiseProduct(g); else thd.noalias() = negGi * g;  // eq. (22)
    } else {
      thd.setZero();
    }
    return OK;
  }

  // The implicit update's increment Δθ̂ (update (I) of rac/controllers/adaptation.py, whose
  // implicit_increment this follows line by line) after compute() at (q, θ̂_k):
  //   Δθ̂ = -T w² Γ⁻¹ Yᵀ (c D̂ + T² w² Y Γ⁻¹ Yᵀ)⁻¹ c D̂ s - T σ Γ⁻¹ θ̂,
  // and τ += Y Δθ̂ (τ_k = Y θ̂_{k+1} - K_r s_k, eq. (18)). Y (n, p) is formed here, by the two
  // regressor calls of rac/robot/regressor.py (Y(q, x, a) - Y_0(q, y, 0)), at compute()'s x, y, a.
  // D_ null: D̂ = M(q) of the controller's model (CoreParams.model's inertias), by CRBA.
  void implicit(const double* q_, const double* th_, const double* D_, double dt, double c, double* tau_,
                double* dth_) {
    Eigen::Map<const VectorXd> q(q_, n), th(th_, p);
    Eigen::Map<VectorXd> tau(tau_, n), d(dth_, p);
    MatNN D(n, n);
    if (D_ != nullptr) {
      D = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(D_, n, n);
    } else {
      pin::crba(model, data_m, q);  // the upper triangle
      D = data_m.M;
      D.template triangularView<Eigen::StrictlyLower>() = D.transpose();
    }
    VectorXd xq = xv, yq = yv, aq = a;
    Ystd = pin::computeJointTorqueRegressor(model, data, q, xq, aq);
    Ystd -= pin::computeJointTorqueRegressor(model_ng, data_ng, q, yq, zero_n);
    if (selection) {
      for (int j = 0; j < p; ++j) Yp.col(j) = Ystd.col(idx[j]);
    } else {
      Yp.noalias() = Ystd * E;
    }
    if (gi_diag) PYt = (-negGi_d).asDiagonal() * Yp.transpose(); else PYt.noalias() = -negGi * Yp.transpose();
    MatNN cD = c * D;
    double Tw2 = dt * w * w;
    MatNN Sm = cD;
    Sm.noalias() += (dt * Tw2) * (Yp * PYt);
    VecN r(n);
    r.noalias() = cD * s;
    Eigen::LLT<MatNN> llt(Sm);
    VecN x = llt.info() == Eigen::Success ? VecN(llt.solve(r)) : VecN(Sm.partialPivLu().solve(r));
    d.noalias() = -Tw2 * (PYt * x);
    if (sigma != 0.0) {
      if (gi_diag) d += (dt * sigma) * negGi_d.cwiseProduct(th); else d.noalias() += (dt * sigma) * (negGi * th);
    }
    tau.noalias() += Yp * d;
  }

  // The controller model's body inertias (and armature) for D̂ = M(q): per body (row) m, c (3), and the inertia
  // about the centre of mass I_xx, I_xy, I_yy, I_xz, I_yz, I_zz (a body may be massless, which
  // the dynamic-parameter form m c cannot give back).
  void set_inertias(const MatrixXd& I, const VectorXd& armature) {
    if ((int)I.rows() != n || (int)I.cols() != 10) throw std::invalid_argument("set_inertias needs an (n, 10) array");
    if ((int)armature.size() != n) throw std::invalid_argument("set_inertias needs n armature values");
    model.armature = armature;  // CRBA adds it to M's diagonal, as pinocchio.crba does
    for (int i = 0; i < n; ++i) {
      Eigen::Matrix3d Ic;
      Ic << I(i, 4), I(i, 5), I(i, 7), I(i, 5), I(i, 6), I(i, 8), I(i, 7), I(i, 8), I(i, 9);
      model.inertias[i + 1] = pin::Inertia(I(i, 0), Eigen::Vector3d(I(i, 1), I(i, 2), I(i, 3)), pin::Symmetric3(Ic));
    }
    data_m = pin::Data(model);
    has_inertias = true;
  }

  // the fused closed-loop right-hand side's plant (set_plant) and its torque buffer
  std::shared_ptr<NativePlant> plant;
  VectorXd cl_tau;
};

// The bound Core: the fixed-size path for n <= NMAX (unless CoreParams.dynamic_size), else the
// dynamic-size one; with() calls f on the one it holds.
struct Core {
  std::unique_ptr<CoreT<NMAX>> fixed;
  std::unique_ptr<CoreT<Eigen::Dynamic>> dyn;
  explicit Core(const CoreParams& P) {
    if (P.dynamic_size || (int)P.model.joint_types.size() > NMAX)
      dyn = std::make_unique<CoreT<Eigen::Dynamic>>(P);
    else
      fixed = std::make_unique<CoreT<NMAX>>(P);
  }
  template <class F>
  decltype(auto) with(F&& f) {
    if (fixed) return f(*fixed);
    return f(*dyn);
  }
};

// nanobind's ndarray arguments, for the implicit step (its cost is the implicit update's, not these)
typedef nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu> In;
typedef nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu> Out;

template <class C>
static bool sizes_ok(const C& c, const In& q, const In& qd, const In& th) {
  return (int)q.shape(0) == c.n && (int)qd.shape(0) == c.n && (int)th.shape(0) == c.p;
}

// A float64 vector argument: its data and length. An aligned, native-endian, C-contiguous 1-D
// float64 ndarray (writable for outputs) is read in place; another ndarray input is converted
// (a contiguous float64 copy, held until the call returns), as nanobind's casters did; anything
// else raises TypeError, and the Python side then converts and checks its inputs and calls again.
struct VecArg {
  double* data = nullptr;
  int len = 0;
  PyObject* owned = nullptr;
  VecArg(nb::handle h, bool out) {
    PyObject* o = h.ptr();
    if (PyArray_Check(o)) {
      PyArrayObject* a = reinterpret_cast<PyArrayObject*>(o);
      if (PyArray_NDIM(a) == 1 && PyArray_TYPE(a) == NPY_DOUBLE && PyArray_ISNOTSWAPPED(a) &&
          (out ? PyArray_ISCARRAY(a) : PyArray_ISCARRAY_RO(a))) {
        set(a);
        return;
      }
      if (!out && PyArray_NDIM(a) == 1) {
        owned = PyArray_FromAny(o, PyArray_DescrFromType(NPY_DOUBLE), 1, 1, NPY_ARRAY_CARRAY_RO, nullptr);
        if (owned) {
          set(reinterpret_cast<PyArrayObject*>(owned));
          return;
        }
        PyErr_Clear();
      }
    }
    throw nb::type_error(out ? "expected a writable contiguous float64 vector" : "expected a float64 vector");
  }
  void set(PyArrayObject* a) {
    len = (int)PyArray_DIM(a, 0);
    data = static_cast<double*>(PyArray_DATA(a));
  }
  ~VecArg() { Py_XDECREF(owned); }
  VecArg(const VecArg&) = delete;
  VecArg& operator=(const VecArg&) = delete;
};

// A new NumPy float64 vector holding a copy of v (NumPy's C API: nanobind's Eigen caster costs
// ~1 µs per array, and a sample reads a dozen).
template <class V>
static nb::object np_vec(const V& v) {
  npy_intp dim = (npy_intp)v.size();
  PyObject* a = PyArray_SimpleNew(1, &dim, NPY_DOUBLE);
  if (!a) throw nb::python_error();
  if (dim) std::memcpy(PyArray_DATA(reinterpret_cast<PyArrayObject*>(a)), v.data(), sizeof(double) * dim);
  return nb::steal(a);
}

// step()'s input checks (Controller._check_measurement's, as sums): q, q̇ finite and not overflowing,
// dt > 0 finite, t finite, θ̂ finite. A Code.
template <class C>
static int step_inputs(const C& c, double t, const double* qp, const double* qdp, const double* thp, double dt) {
  double ss = 0;
  for (int i = 0; i < c.n; ++i) ss += qp[i] + qdp[i];
  if (!std::isfinite(ss)) {
    for (int i = 0; i < c.n; ++i)
      if (!std::isfinite(qp[i]) || !std::isfinite(qdp[i])) return NONFINITE;
    return TOO_LARGE;
  }
  if (!(dt > 0) || !std::isfinite(dt)) return BAD_DT;
  if (!std::isfinite(t)) return BAD_INPUT;
  double st = 0;
  for (int j = 0; j < c.p; ++j) st += thp[j];
  return std::isfinite(st) ? OK : BAD_INPUT;
}

// After compute(): τ finite, the state and signals kept for last_output, then θ̂ + dt θ̂̇ into thn
// (which holds θ̂̇ on entry; left as θ̂̇ and refused if the sum is not finite), the effort test.
template <class C>
static int step_finish(C& c, double t, const double* qp, const double* qdp, const double* thp, double dt,
                       const double* taup, double* thn) {
  double tt = 0;
  for (int i = 0; i < c.n; ++i) tt += taup[i] * taup[i];
  if (!std::isfinite(tt)) return BAD_TORQUE;
  c.last_t = t;
  c.last_q = Eigen::Map<const VectorXd>(qp, c.n);
  c.last_qd = Eigen::Map<const VectorXd>(qdp, c.n);
  c.last_th = Eigen::Map<const VectorXd>(thp, c.p);
  c.snapshot(c.step_sig, taup, thn);
  double sn = 0;
  for (int j = 0; j < c.p; ++j) sn += thp[j] + dt * thn[j];
  if (!std::isfinite(sn)) return BAD_THETA;  // θ̂ left unchanged: th_new is discarded
  for (int j = 0; j < c.p; ++j) thn[j] = thp[j] + dt * thn[j];
  for (int i = 0; i < c.n; ++i)
    if (std::abs(taup[i]) > c.effort[i]) return EFFORT;  // computed, returned, warned
  return OK;
}

// The explicit step at (t, q, q̇, θ̂): the input checks, compute() (τ into taup, θ̂̇ into thn) and
// step_finish (θ̂ + dt θ̂̇ into thn). Core.step, Core.step_advance and Core.run_sampled all take it. A Code.
template <class C>
static int step_explicit(C& c, double t, const double* qp, const double* qdp, const double* thp, double dt,
                         double* taup, double* thn) {
  int code = step_inputs(c, t, qp, qdp, thp, dt);
  if (!code) code = c.compute(t, qp, qdp, thp, taup, thn);  // θ̂̇ into thn
  return code ? code : step_finish(c, t, qp, qdp, thp, dt, taup, thn);  // explicit Euler
}

NB_MODULE(_core, mod) {
  mod.doc() = "rac's native adaptive-controller step (see rac/_native/_core.cpp)";
  rac_check_pinocchio_version();
  mod.attr("source_hash") = RAC_SOURCE_HASH;
  if (_import_array() < 0) throw nb::python_error();
  nb::enum_<Code>(mod, "Code")
      .value("OK", OK).value("SHAPE", SHAPE).value("NONFINITE", NONFINITE).value("TOO_LARGE", TOO_LARGE)
      .value("BAD_DT", BAD_DT).value("SINGULAR", SINGULAR).value("BAD_TORQUE", BAD_TORQUE)
      .value("BAD_THETA", BAD_THETA).value("BAD_INPUT", BAD_INPUT).value("EFFORT", EFFORT);
  nb::enum_<TaskKind>(mod, "TaskKind").value("rows", TASK_ROWS).value("pose", TASK_POSE);
  nb::enum_<PathKind>(mod, "PathKind")
      .value("circle", PATH_CIRCLE).value("fixed", PATH_FIXED).value("minimum_jerk", PATH_MINIMUM_JERK)
      .value("fixed_pose", PATH_FIXED_POSE);
  nb::enum_<WeightKind>(mod, "WeightKind")
      .value("constant", W_CONSTANT).value("power", W_POWER).value("exponential", W_EXPONENTIAL)
      .value("paper", W_PAPER);
  nb::class_<ModelArrays>(mod, "ModelArrays", "A fixed-base Pinocchio model as plain arrays (see _core.cpp)")
      .def(nb::init<>())
      .def_rw("joint_types", &ModelArrays::joint_types)
      .def_rw("joint_axes", &ModelArrays::joint_axes)
      .def_rw("joint_parents", &ModelArrays::joint_parents)
      .def_rw("joint_placements", &ModelArrays::joint_placements)
      .def_rw("gravity", &ModelArrays::gravity)
      .def_rw("inertias", &ModelArrays::inertias)
      .def_rw("armature", &ModelArrays::armature);
  nb::class_<CoreParams>(mod, "CoreParams", "The core's parameters by name (see _core.cpp)")
      .def(nb::init<>())
      .def_rw("model", &CoreParams::model)
      .def_rw("task", &CoreParams::task)
      .def_rw("frame_parent", &CoreParams::frame_parent)
      .def_rw("frame_placement", &CoreParams::frame_placement)
      .def_rw("row0", &CoreParams::row0)
      .def_rw("dim", &CoreParams::dim)
      .def_rw("path", &CoreParams::path)
      .def_rw("path_params", &CoreParams::path_params)
      .def_rw("weighting", &CoreParams::weighting)
      .def_rw("weighting_params", &CoreParams::weighting_params)
      .def_rw("saturated", &CoreParams::saturated)
      .def_rw("w_max", &CoreParams::w_max)
      .def_rw("quadratic", &CoreParams::quadratic)
      .def_rw("lam_M", &CoreParams::lam_M)
      .def_rw("center", &CoreParams::center)
      .def_rw("gamma", &CoreParams::gamma)
      .def_rw("lam", &CoreParams::lam)
      .def_rw("min_singular_value", &CoreParams::min_singular_value)
      .def_rw("theta_bar", &CoreParams::theta_bar)
      .def_rw("sigma0", &CoreParams::sigma0)
      .def_rw("sigma_width", &CoreParams::sigma_width)
      .def_rw("adapt", &CoreParams::adapt)
      .def_rw("K_r", &CoreParams::K_r)
      .def_rw("Gamma_inv", &CoreParams::Gamma_inv)
      .def_rw("embedding", &CoreParams::embedding)
      .def_rw("effort", &CoreParams::effort)
      .def_rw("dynamic_size", &CoreParams::dynamic_size);
  nb::enum_<DisturbanceKind>(mod, "DisturbanceKind")
      .value("constant", DIST_CONSTANT).value("sinusoid", DIST_SINUSOID).value("series", DIST_SERIES);
  nb::class_<DisturbanceTerm>(mod, "DisturbanceTerm", "One term of a plant's disturbance torque (see _core.cpp)")
      .def(nb::init<>())
      .def_rw("kind", &DisturbanceTerm::kind)
      .def_rw("a", &DisturbanceTerm::a)
      .def_rw("b", &DisturbanceTerm::b)
      .def_rw("c", &DisturbanceTerm::c)
      .def_rw("d", &DisturbanceTerm::d)
      .def_rw("times", &DisturbanceTerm::times)
      .def_rw("values", &DisturbanceTerm::values);
  nb::class_<NativePlant>(mod, "Plant", "rac.sim.PinocchioPlant's dynamics and RK4 sub-steps (see _core.cpp)")
      .def(nb::init<const ModelArrays&, const VectorXd&>(), nb::arg("model"), nb::arg("friction"))
      .def("set_disturbance", &NativePlant::set_disturbance, nb::arg("terms"))
      .def("advance",  // (q, q̇) at t + dt into q_out, qd_out: `substeps` RK4 steps under τ, friction F_v
           [](NativePlant& pl, double t, nb::handle q_, nb::handle qd_, nb::handle tau_, nb::handle fr_, double dt,
              int substeps, nb::handle qo_, nb::handle qdo_) -> int {
             VecArg q(q_, false), qd(qd_, false), tau(tau_, false), fr(fr_, false), qo(qo_, true), qdo(qdo_, true);
             const int n = pl.n;
             if (q.len != n || qd.len != n || tau.len != n || fr.len != n || qo.len != n || qdo.len != n) return SHAPE;
             if (substeps < 1 || !(dt > 0) || !std::isfinite(dt)) return BAD_DT;
             pl.advance(t, q.data, qd.data, tau.data, fr.data, dt, substeps, qo.data, qdo.data);
             return OK;
           })
      .def("acceleration",  // q̈ at (t, q, q̇) under τ, friction F_v and the disturbance, into qdd
           [](NativePlant& pl, double t, nb::handle q_, nb::handle qd_, nb::handle tau_, nb::handle fr_,
              nb::handle qdd_) -> int {
             VecArg q(q_, false), qd(qd_, false), tau(tau_, false), fr(fr_, false), qdd(qdd_, true);
             const int n = pl.n;
             if (q.len != n || qd.len != n || tau.len != n || fr.len != n || qdd.len != n) return SHAPE;
             std::vector<double> z(2 * n), out(2 * n);
             std::copy(q.data, q.data + n, z.begin());
             std::copy(qd.data, qd.data + n, z.begin() + n);
             pl.rhs(t, z.data(), tau.data, fr.data, out.data());
             std::copy(out.begin() + n, out.end(), qdd.data);
             return OK;
           })
      .def("mass_matrices",  // M(q) by CRBA (armature on the diagonal, as pinocchio.crba) at each row of Q (N n),
           // into out (N n n, row-major, symmetric): the plant's mass_matrix at many states in one call
           [](NativePlant& pl, nb::handle Q_, nb::handle out_) -> int {
             VecArg Q(Q_, false), out(out_, true);
             const int n = pl.n;
             if (n == 0 || Q.len % n || out.len != (Q.len / n) * n * n) return SHAPE;
             const int N = Q.len / n;
             for (int k = 0; k < N; ++k) {
               const Eigen::Map<const VectorXd> q(Q.data + (size_t)k * n, n);
               pin::crba(pl.model, pl.data, q);  // the upper triangle of data.M
               double* M = out.data + (size_t)k * n * n;
               for (int i = 0; i < n; ++i)
                 for (int j = 0; j < n; ++j) M[i * n + j] = i <= j ? pl.data.M(i, j) : pl.data.M(j, i);
             }
             return OK;
           })
      .def_ro("n", &NativePlant::n);
  nb::class_<Core>(mod, "Core")
      .def(nb::init<const CoreParams&>(), nb::arg("params"))
      .def("step",
           [](Core& core, double t, nb::handle q_, nb::handle qd_, double dt, nb::handle th_, nb::handle tau_,
              nb::handle thn_) -> int {
             VecArg q(q_, false), qd(qd_, false), th(th_, false), tau(tau_, true), thn_a(thn_, true);
             return core.with([&](auto& c) -> int {
               if (q.len != c.n || qd.len != c.n || th.len != c.p || tau.len != c.n || thn_a.len != c.p) return SHAPE;
               const double *qp = q.data, *qdp = qd.data, *thp = th.data;
               double *taup = tau.data, *thn = thn_a.data;
               return step_explicit(c, t, qp, qdp, thp, dt, taup, thn);
             });
           })
      .def("step_advance",
           // step() and then the plant's advance() under its τ, in one call (the sampled loop's fused
           // sample, AdaptiveController.closed_loop_step): the plant is advanced when the step returns OK
           // or EFFORT (τ computed, beyond an effort limit: the caller warns), as step + advance would.
           [](Core& core, NativePlant& pl, double t, nb::handle q_, nb::handle qd_, double dt, nb::handle th_,
              nb::handle tau_, nb::handle thn_, nb::handle fr_, int substeps, nb::handle qo_,
              nb::handle qdo_) -> int {
             VecArg q(q_, false), qd(qd_, false), th(th_, false), tau(tau_, true), thn_a(thn_, true);
             VecArg fr(fr_, false), qo(qo_, true), qdo(qdo_, true);
             return core.with([&](auto& c) -> int {
               const int n = c.n;
               if (q.len != n || qd.len != n || th.len != c.p || tau.len != n || thn_a.len != c.p || pl.n != n ||
                   fr.len != n || qo.len != n || qdo.len != n || substeps < 1)
                 return SHAPE;
               const double *qp = q.data, *qdp = qd.data, *thp = th.data;
               double *taup = tau.data, *thn = thn_a.data;
               const int code = step_explicit(c, t, qp, qdp, thp, dt, taup, thn);
               if (code == OK || code == EFFORT) pl.advance(t, qp, qdp, taup, fr.data, dt, substeps, qo.data, qdo.data);
               return code;
             });
           })
      .def("run_sampled",
           // `count` fused samples k0, k0 + 1, ... of the sampled loop (step_advance's step and sub-steps, in its
           // order) in one call, written where rac.sim.drivers' Python loop writes them: the state before each
           // step into row j0 + s of the block buffers bq, bqd, bth (n, n, p per row); at an output sample
           // (k % every == 0, i = k / every) τ, x, x_d, e, v, a, ρ = w s, w, σ (the step's last_output) and the
           // applied τ into row i of the flattened record arrays. It stops before the first sample whose step
           // returns a code (EFFORT too, unless effort_ok: the caller has warned), without writing it: the
           // caller runs that sample by step_advance, which raises or warns. Returns (samples done, that code);
           // q_out, qd_out, th_out hold the state after the last sample done, tau_out its τ.
           [](Core& core, NativePlant& pl, nb::handle times_, int k0, int count, int every, double dt,
              nb::handle q_, nb::handle qd_, nb::handle th_, nb::handle fr_, int substeps, bool effort_ok,
              nb::handle bq_, nb::handle bqd_, nb::handle bth_, int j0, nb::handle tau_, nb::handle x_,
              nb::handle xd_, nb::handle e_, nb::handle v_, nb::handle a_, nb::handle rho_, nb::handle w_,
              nb::handle sg_, nb::handle ap_, nb::handle qo_, nb::handle qdo_, nb::handle tho_,
              nb::handle tlo_) -> nb::tuple {
             VecArg times(times_, false), qi(q_, false), qdi(qd_, false), thi(th_, false), fr(fr_, false);
             VecArg bq(bq_, true), bqd(bqd_, true), bth(bth_, true), tau(tau_, true), x(x_, true), xd(xd_, true);
             VecArg e(e_, true), v(v_, true), a(a_, true), rho(rho_, true), w(w_, true), sg(sg_, true);
             VecArg ap(ap_, true), qo(qo_, true), qdo(qdo_, true), tho(tho_, true), tlo(tlo_, true);
             return core.with([&](auto& c) -> nb::tuple {
               const int n = c.n, p = c.p;
               const int N = w.len;  // output samples
               const int rows = n ? bq.len / n : 0;
               const int mx = N ? x.len / N : 0, mxd = N ? xd.len / N : 0, me = N ? e.len / N : 0;
               bool ok = qi.len == n && qdi.len == n && thi.len == p && fr.len == n && qo.len == n &&
                         qdo.len == n && tho.len == p && tlo.len == n && pl.n == n && substeps >= 1 && every >= 1 && k0 >= 0 &&
                         count >= 0 && j0 >= 0 && j0 + count <= rows && bqd.len == rows * n && bth.len == rows * p &&
                         tau.len == N * n && v.len == N * n && a.len == N * n && rho.len == N * n &&
                         sg.len == N && ap.len == N * n && x.len == N * mx && xd.len == N * mxd && e.len == N * me &&
                         k0 + count <= times.len && (k0 + count - 1) / every < N;
               if (!ok) return nb::make_tuple(0, (int)SHAPE);
               std::vector<double> q(qi.data, qi.data + n), qd(qdi.data, qdi.data + n), th(thi.data, thi.data + p);
               std::vector<double> tv(n), thn(p), q1(n), qd1(n);
               int done = 0, code = OK;
               for (; done < count; ++done) {
                 const int k = k0 + done;
                 const double t = times.data[k];
                 code = step_explicit(c, t, q.data(), qd.data(), th.data(), dt, tv.data(), thn.data());
                 if (code == EFFORT && effort_ok) code = OK;
                 if (code) break;
                 const int j = j0 + done;
                 std::copy(q.begin(), q.end(), bq.data + (size_t)j * n);
                 std::copy(qd.begin(), qd.end(), bqd.data + (size_t)j * n);
                 std::copy(th.begin(), th.end(), bth.data + (size_t)j * p);
                 pl.advance(t, q.data(), qd.data(), tv.data(), fr.data, dt, substeps, q1.data(), qd1.data());
                 if (k % every == 0) {
                   const size_t i = (size_t)(k / every);
                   const auto& g = c.step_sig;
                   for (int r = 0; r < n; ++r) {
                     tau.data[i * n + r] = g.tau[r];
                     ap.data[i * n + r] = g.tau[r];
                     v.data[i * n + r] = g.v[r];
                     a.data[i * n + r] = g.a[r];
                     rho.data[i * n + r] = g.w * g.s[r];  // ρ = w_t (q̇ - v), eq. (20), as signals() gives it
                   }
                   for (int r = 0; r < mx && r < g.xpos.size(); ++r) x.data[i * mx + r] = g.xpos[r];
                   for (int r = 0; r < mxd && r < g.xdes.size(); ++r) xd.data[i * mxd + r] = g.xdes[r];
                   for (int r = 0; r < me && r < g.e.size(); ++r) e.data[i * me + r] = g.e[r];
                   w.data[i] = g.w;
                   sg.data[i] = g.sigma;
                 }
                 std::copy(tv.begin(), tv.end(), tlo.data);  // the applied τ of the last sample done
                 q.swap(q1);
                 qd.swap(qd1);
                 th.swap(thn);
               }
               std::copy(q.begin(), q.end(), qo.data);
               std::copy(qd.begin(), qd.end(), qdo.data);
               std::copy(th.begin(), th.end(), tho.data);
               return nb::make_tuple(done, code);
             });
           })
      .def("step_implicit",
           [](Core& core, double t, In q, In qd, double dt, In th, nb::ndarray<const double, nb::ndim<2>, nb::c_contig,
              nb::device::cpu> D, double cs, Out tau, Out th_new) -> int {
             return core.with([&](auto& c) -> int {
               // step()'s checks and bookkeeping, with the implicit update instead of the explicit one
               // D: (n, n) D̂, or (0, 0) for M(q) of the controller's model (CoreParams.model)
               bool own_D = D.shape(0) == 0 && D.shape(1) == 0 && c.has_inertias;
               if (!sizes_ok(c, q, qd, th) || (int)tau.shape(0) != c.n || (int)th_new.shape(0) != c.p ||
                   (!own_D && ((int)D.shape(0) != c.n || (int)D.shape(1) != c.n)))
                 return SHAPE;
               const double *qp = q.data(), *qdp = qd.data(), *thp = th.data();
               double* thn = th_new.data();
               int code = step_inputs(c, t, qp, qdp, thp, dt);
               if (!code) code = c.compute(t, qp, qdp, thp, tau.data(), thn);  // τ at θ̂_k; thn: scratch
               if (code) return code;
               if (c.adapt) {
                 c.implicit(qp, thp, own_D ? nullptr : D.data(), dt, cs, tau.data(), c.dth.data());
                 for (int j = 0; j < c.p; ++j) thn[j] = c.dth[j] / dt;  // the rate applied over the period
               } else {
                 for (int j = 0; j < c.p; ++j) thn[j] = 0.0;
               }
               return step_finish(c, t, qp, qdp, thp, dt, tau.data(), thn);  // θ̂ + T (Δθ̂ / T), as Controller._accept
             });
           })
      .def("rates",
           [](Core& core, double t, nb::handle q_, nb::handle qd_, nb::handle th_, nb::handle tau_, nb::handle thd_) -> int {
             VecArg q(q_, false), qd(qd_, false), th(th_, false), tau(tau_, true), thd(thd_, true);
             return core.with([&](auto& c) -> int {
               if (q.len != c.n || qd.len != c.n || th.len != c.p || tau.len != c.n || thd.len != c.p) return SHAPE;
               const double *qp = q.data, *qdp = qd.data, *thp = th.data;
               double *taup = tau.data, *thdp = thd.data;
               // Controller's checks, as sums: finite inputs, finite outputs
               double si = t;
               for (int i = 0; i < c.n; ++i) si += qp[i] + qdp[i];
               for (int j = 0; j < c.p; ++j) si += thp[j];
               if (!std::isfinite(si)) return BAD_INPUT;
               int code = c.compute(t, qp, qdp, thp, taup, thdp);
               if (code) return code;
               double so = 0;
               for (int i = 0; i < c.n; ++i) so += taup[i];
               for (int j = 0; j < c.p; ++j) so += thdp[j];
               return std::isfinite(so) ? OK : BAD_TORQUE;
             });
           })
      .def("set_plant",  // the plant of closed_loop: q̈ = ABA(model, q, q̇, τ - friction ⊙ q̇)
           [](Core& core, const ModelArrays& arm, const VectorXd& friction) {
             core.with([&](auto& c) {
               if ((int)arm.joint_types.size() != c.n)
                 throw std::invalid_argument("the plant has another number of joints");
               c.plant = std::make_shared<NativePlant>(arm, friction);
               c.cl_tau = VectorXd::Zero(c.n);
             });
           },
           nb::arg("model"), nb::arg("friction"))
      .def("plant_acceleration",  // q̈ of the plant set by set_plant, as pin.aba (for the tests)
           [](Core& core, nb::handle q_, nb::handle qd_, nb::handle tau_, nb::handle qdd_) -> int {
             VecArg q(q_, false), qd(qd_, false), tau(tau_, false), qdd(qdd_, true);
             return core.with([&](auto& c) -> int {
               if (!c.plant || q.len != c.n || qd.len != c.n || tau.len != c.n || qdd.len != c.n) return SHAPE;
               c.plant->acceleration(q.data, qd.data, tau.data, qdd.data);
               return OK;
             });
           })
      .def("closed_loop",
           // ẏ of the closed loop y = (q, q̇, θ̂): rates()'s τ and θ̂̇ (the same checks) and the plant's
           // q̈, in one call. Any code but OK: the caller recomputes by the Python path, which raises.
           [](Core& core, double t, nb::handle y_, nb::handle yd_) -> int {
             VecArg y(y_, false), yd(yd_, true);
             return core.with([&](auto& c) -> int {
               const int n = c.n, p = c.p;
               if (!c.plant || y.len != 2 * n + p || yd.len != 2 * n + p) return SHAPE;
               const double *qp = y.data, *qdp = y.data + n, *thp = y.data + 2 * n;
               double* ydp = yd.data;
               double* taup = c.cl_tau.data();
               double si = t;  // as rates
               for (int i = 0; i < n; ++i) si += qp[i] + qdp[i];
               for (int j = 0; j < p; ++j) si += thp[j];
               if (!std::isfinite(si)) return BAD_INPUT;
               int code = c.compute(t, qp, qdp, thp, taup, ydp + 2 * n);
               if (code) return code;
               double so = 0;
               for (int i = 0; i < n; ++i) so += taup[i];
               for (int j = 0; j < p; ++j) so += ydp[2 * n + j];
               if (!std::isfinite(so)) return BAD_TORQUE;
               for (int i = 0; i < n; ++i) ydp[i] = qdp[i];
               c.plant->acceleration(qp, qdp, taup, ydp + n);
               return OK;
             });
           })
      .def("last_step",
           [](Core& core) {
             // np_vec, not the Eigen caster (which cost ~1.3 µs a vector; the sampled loop reads it per sample)
             return core.with([](auto& c) {
               return nb::make_tuple(c.last_t, np_vec(c.last_q), np_vec(c.last_qd), np_vec(c.last_th));
             });
           })
      .def("signals",
           [](Core& core, bool of_step) {
             return core.with([&](auto& c) {
               typedef typename std::decay_t<decltype(c)>::Signals Signals;
               const Signals* gp = &c.step_sig;
               Signals live;
               if (!of_step) {
                 c.snapshot(live, c.tau_w.data(), c.g.data());
                 gp = &live;
               }
               const Signals& g = *gp;
               const VectorXd rho = g.w * g.s;
               nb::dict d;
               d["x"] = np_vec(g.xpos);
               d["x_d"] = np_vec(g.xdes);
               d["e"] = np_vec(g.e);
               d["edot"] = np_vec(g.edot);
               d["v"] = np_vec(g.v);
               d["vdot"] = np_vec(g.vdot);
               d["a"] = np_vec(g.a);
               d["rho"] = np_vec(rho);
               d["w"] = g.w;
               d["w_ratio"] = g.wr;
               d["sigma"] = g.sigma;
               if (of_step) {
                 d["tau"] = np_vec(g.tau);
                 d["theta_hat_dot"] = np_vec(g.thd);
               }
               return d;
             });
           },
           nb::arg("of_step") = false)
      .def_prop_ro("smin", [](Core& core) { return core.with([](auto& c) { return c.smin; }); })
      .def_prop_ro("n", [](Core& core) { return core.with([](auto& c) { return c.n; }); })
      .def_prop_ro("p", [](Core& core) { return core.with([](auto& c) { return c.p; }); })
      .def_prop_ro("selection", [](Core& core) { return core.with([](auto& c) { return c.selection; }); })
      .def_prop_ro("dynamic_size", [](Core& core) { return core.dyn != nullptr; });
}
