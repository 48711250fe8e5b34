// Pinocchio's forward dynamics and the arm's generalized gravity over the lanes of a batch, in one
// compiled loop: the batch engine's plant (aerialmanip/sweep/batch.py).
//
// Why this exists: pin.abaInParallel takes one ModelPool, i.e. one model, so a batch whose
// vehicles carry different payloads costs one Python call (about 1 us) per vehicle and step,
// and Pinocchio has no batched computeGeneralizedGravity.  Here each lane brings its own
// inertias, and the loop calls Pinocchio's own compiled aba and computeGeneralizedGravity:
// the explicit instantiations in libpinocchio_default (PINOCCHIO_ENABLE_TEMPLATE_
// INSTANTIATION, arguments as Eigen::Ref<const VectorXd>).  Nothing of the dynamics is
// written here.
//
// The Model and Data objects are the ones Python holds (pin.Model, pin.Data), reached through
// boost.python's converters; Python owns them and keeps them alive.  The lanes of a batch fly
// one robot and differ only in inertias (payloads add to a link's inertia): each thread has
// a copy of the robot's model and a Data, and before each lane's aba the thread's model takes
// that lane's inertias where lanes differ, copied number for number (mass, lever, the 6
// numbers of the rotational inertia) from the lane's own model.  Sharing the memory this way is what keeps
// 256 distinct payloads as fast as one: 256 models of their own, each read
// in turn, miss the cache (the first version of this loop did that, and was slower).
// am_same_but_inertias checks a lane's model against the robot's before it is used, and the
// loader checks, on the real robot, that the results equal pin.abaInParallel and
// pin.rneaInParallel bit for bit before the batch engine uses them.
//
// Layout: Q is nq x n, V, TAU, A and G are nv x n, column-major (a lane per column);
// INERTIAS is varying joints x n of INERTIA_NUMBERS each (am_read_inertias).
#include <boost/python.hpp>
#include <omp.h>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/rnea.hpp>

namespace {
typedef pinocchio::Model Model;
typedef pinocchio::Data Data;
typedef Eigen::Map<const Eigen::VectorXd> ConstColumn;
typedef Eigen::Map<Eigen::VectorXd> Column;
typedef Eigen::Ref<const Eigen::VectorXd> Input;  // the argument type of the compiled instantiations
constexpr long INERTIA_NUMBERS = 10;                // mass, lever (3), rotational inertia (6)

template <typename T>
void* address_of(PyObject* object) {
  boost::python::extract<T&> held(object);
  return held.check() ? static_cast<void*>(&held()) : nullptr;
}

int check_workspaces(int threads, Model* const* models, Data* const* datas) {
  if (threads < 1) return 1;
  for (int t = 0; t < threads; ++t)
    if (models[t] == nullptr || datas[t] == nullptr || models[t]->njoints != models[0]->njoints) return 2;
  return 0;
}

void set_inertia(Model& model, long joint, const double* numbers) {
  const pinocchio::Inertia::Vector3 lever(numbers[1], numbers[2], numbers[3]);
  pinocchio::Symmetric3::Vector6 rotational;
  rotational << numbers[4], numbers[5], numbers[6], numbers[7], numbers[8], numbers[9];
  model.inertias[(size_t)joint] = pinocchio::Inertia(numbers[0], lever, pinocchio::Symmetric3(rotational));
}
}  // namespace

extern "C" {

// The C++ object inside a pin.Model or a pin.Data (NULL if the object is not one).  GIL held.
void* am_model_address(PyObject* object) { return address_of<Model>(object); }
void* am_data_address(PyObject* object) { return address_of<Data>(object); }

long am_inertia_numbers() { return INERTIA_NUMBERS; }

// out (n x njoints x INERTIA_NUMBERS) <- the stored numbers of each joint's inertia in models[k].
void am_read_inertias(long n, const Model* const* models, double* out) {
  for (long k = 0; k < n; ++k)
    for (const pinocchio::Inertia& inertia : models[k]->inertias) {
      out[0] = inertia.mass();
      for (int i = 0; i < 3; ++i) out[1 + i] = inertia.lever()[i];
      for (int i = 0; i < 6; ++i) out[4 + i] = inertia.inertia().data()[i];
      out += INERTIA_NUMBERS;
    }
}

// model's inertias <- numbers (njoints x INERTIA_NUMBERS, as am_read_inertias writes them).
void am_write_inertias(Model* model, const double* numbers) {
  for (long j = 0; j < model->njoints; ++j) set_inertia(*model, j, numbers + j * INERTIA_NUMBERS);
}

// 1 when b equals a but for its inertias (same tree, placements, limits, gravity, ...).
int am_same_but_inertias(const Model* a, const Model* b) {
  if (a->njoints != b->njoints) return 0;
  Model copy(*b);
  copy.inertias = a->inertias;
  return copy == *a ? 1 : 0;
}

// A(:, k) = aba(robot with lane k's inertias, q = Q(:, k), v = V(:, k), tau = TAU(:, k)) in the
// given convention (WORLD as in pin.abaInParallel, LOCAL as pin.aba's default).  models[t], datas[t]: thread t's copy of the robot's
// model and its Data.  The joints whose inertias differ between lanes are JOINTS (count
// varying); lane k's are INERTIAS[k * varying * INERTIA_NUMBERS ...], written into the
// thread's model before its aba (the other joints' inertias, equal in every lane, are in the
// copies already: am_write_inertias).  Returns 0, or non-zero (nothing written) when the
// workspaces are missing or disagree in size.
int am_aba_convention(long n, int threads, Model* const* models, Data* const* datas, long varying, const long* JOINTS,
                      const double* INERTIAS, const double* Q, const double* V, const double* TAU, double* A,
                      pinocchio::Convention convention) {
  if (const int status = check_workspaces(threads, models, datas)) return status;
  for (long j = 0; j < varying; ++j)
    if (JOINTS[j] < 0 || JOINTS[j] >= models[0]->njoints) return 3;
  const long nq = models[0]->nq, nv = models[0]->nv, stride = varying * INERTIA_NUMBERS;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (long k = 0; k < n; ++k) {
    const int t = omp_get_thread_num();
    Model& model = *models[t];
    for (long j = 0; j < varying; ++j) set_inertia(model, JOINTS[j], INERTIAS + k * stride + j * INERTIA_NUMBERS);
    const Input q = ConstColumn(Q + k * nq, nq), v = ConstColumn(V + k * nv, nv), tau = ConstColumn(TAU + k * nv, nv);
    Column(A + k * nv, nv) = pinocchio::aba(model, *datas[t], q, v, tau, convention);
  }
  return 0;
}

int am_aba(long n, int threads, Model* const* models, Data* const* datas, long varying, const long* JOINTS,
           const double* INERTIAS, const double* Q, const double* V, const double* TAU, double* A) {
  return am_aba_convention(n, threads, models, datas, varying, JOINTS, INERTIAS, Q, V, TAU, A,
                           pinocchio::Convention::WORLD);
}

// am_aba with its arguments packed into one array of 64-bit words (pointers and counts), in
// am_aba's order, then the convention (0 WORLD, 1 LOCAL): the form a compiled (numba) step
// loop calls through a function pointer, with no Python between steps.
int am_aba_packed(const long* a) {
  return am_aba_convention(a[0], (int)a[1], (Model* const*)a[2], (Data* const*)a[3], a[4], (const long*)a[5],
                           (const double*)a[6], (const double*)a[7], (const double*)a[8], (const double*)a[9],
                           (double*)a[10], a[11] ? pinocchio::Convention::LOCAL : pinocchio::Convention::WORLD);
}

// G(6:, k) = the arm rows of g(Q(:, k)), from computeGeneralizedGravity on the arm alone:
// arms[t] is thread t's copy of the robot with its free flyer locked at the identity
// (pin.buildReducedModel), whose gravity becomes the world's gravity GRAVITY_W seen from the
// base, R_WB^T g.  The whole robot's pass starts the same way (a_gf = liMi.actInv(-g) at the
// free flyer, its rotation from the quaternion as the joint computes it), so the arm rows are
// the whole robot's bit for bit (checked by the loader) for a third less work.  Rows 0-5 are
// not written.  nq, nv: the whole robot's sizes (Q, G are nq x n and nv x n).
int am_arm_gravity(long n, int threads, Model* const* arms, Data* const* datas, long nq, long nv,
                   const double* GRAVITY_W, const double* Q, double* G) {
  if (const int status = check_workspaces(threads, arms, datas)) return status;
  if (arms[0]->nq != nq - 7 || arms[0]->nv != nv - 6) return 3;
  const Eigen::Map<const Eigen::Vector3d> gravity_W(GRAVITY_W);
  const long n_arm = nv - 6;
#pragma omp parallel for schedule(static) num_threads(threads) if (threads > 1)
  for (long k = 0; k < n; ++k) {
    const int t = omp_get_thread_num();
    Model& arm = *arms[t];
    const Eigen::Map<const Eigen::Quaterniond> quat_WB(Q + k * nq + 3);  // (x, y, z, w), Pinocchio's layout
    const Eigen::Matrix3d R_WB = quat_WB.matrix();
    arm.gravity.linear(R_WB.transpose() * gravity_W);
    const Input q_arm = ConstColumn(Q + k * nq + 7, nq - 7);
    Column(G + k * nv + 6, n_arm) = pinocchio::computeGeneralizedGravity(arm, *datas[t], q_arm);
  }
  return 0;
}

// am_arm_gravity with its arguments packed as am_aba_packed's, in am_arm_gravity's order.
int am_arm_gravity_packed(const long* a) {
  return am_arm_gravity(a[0], (int)a[1], (Model* const*)a[2], (Data* const*)a[3], a[4], a[5], (const double*)a[6],
                        (const double*)a[7], (double*)a[8]);
}

}  // extern "C"
