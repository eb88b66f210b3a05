// The momentum residual from Pinocchio in C++, one sample at a time (the peer of
// benchmarks/bench_residual.py), with the trapezoid recursion of tests/conftest.py
// pin_reference_residual, in one of two modes:
//   api:   p = M(q) dq (crba), beta = g - C(q, dq)^T dq (computeCoriolisMatrix,
//          computeGeneralizedGravity): the matrices, O(n^2);
//   fused: O(n) passes and no matrix (joints of one degree of freedom): forward kinematics
//          and the joints' world axes S_j, then one backward pass accumulating each
//          subtree's spatial momentum h_j = sum I_i v_i and gravity wrench f_j (world
//          frame), p_j = S_j . h_j, beta_j = S_j . f_j - (v_j x S_j) . h_j
//          (dS_j/dt = v_j x S_j and C^T dq = dM/dt dq - C dq).
// Usage: bench_residual_pinocchio MODEL.bin DATA.bin OUT.bin K repeats api|fused
//   DATA.bin: int64 n, int64 nv, then t[n], q[n*nv], dq[n*nv], tau[n*nv] (float64, row-major)
//   prints the best wall time over `repeats` runs and the CPU time of that run, in seconds;
//   writes r[n*nv] to OUT.bin.
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <string>
#include <vector>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/serialization.hpp>

using Vec = Eigen::VectorXd;

struct Fused {
  std::vector<pinocchio::Force> h, f;
  std::vector<pinocchio::Motion> v;
  explicit Fused(const pinocchio::Model &m) : h(m.njoints), f(m.njoints), v(m.njoints) {}
  template <class Q, class V>
  void operator()(const pinocchio::Model &model, pinocchio::Data &data, const Q &q,
                  const V &dq, Vec &p, Vec &beta) {
    pinocchio::forwardKinematics(model, data, q, dq);
    pinocchio::computeJointJacobians(model, data, q);
    for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; ++i) {
      const pinocchio::SE3 &o = data.oMi[i];
      v[i] = o.act(data.v[i]);
      const pinocchio::Inertia oI = o.act(model.inertias[i]);
      h[i] = oI * v[i];
      f[i] = oI * (-model.gravity);
    }
    for (pinocchio::JointIndex i = model.njoints - 1; i > 0; --i) {
      const pinocchio::JointIndex par = model.parents[i];
      if (par > 0) {
        h[par] += h[i];
        f[par] += f[i];
      }
    }
    for (pinocchio::JointIndex i = 1; i < (pinocchio::JointIndex)model.njoints; ++i) {
      const int k = model.joints[i].idx_v();
      const pinocchio::Motion S(data.J.col(k));
      p[k] = S.dot(h[i]);
      beta[k] = S.dot(f[i]) - v[i].cross(S).dot(h[i]);
    }
  }
};

int main(int argc, char **argv) {
  if (argc != 7) return 2;
  pinocchio::Model model;
  model.loadFromBinary(argv[1]);
  pinocchio::Data data(model);
  std::ifstream in(argv[2], std::ios::binary);
  long long n = 0, nv = 0;
  in.read(reinterpret_cast<char *>(&n), 8);
  in.read(reinterpret_cast<char *>(&nv), 8);
  std::vector<double> t(n), q(n * nv), dq(n * nv), tau(n * nv), r(n * nv);
  in.read(reinterpret_cast<char *>(t.data()), 8 * n);
  in.read(reinterpret_cast<char *>(q.data()), 8 * n * nv);
  in.read(reinterpret_cast<char *>(dq.data()), 8 * n * nv);
  in.read(reinterpret_cast<char *>(tau.data()), 8 * n * nv);
  const double K = std::atof(argv[4]);
  const int repeats = std::atoi(argv[5]);
  const bool fused = std::string(argv[6]) == "fused";
  for (int i = 1; i < model.njoints; ++i)
    if (fused && model.joints[i].nv() != 1) return 3;   // fused: 1-dof joints only
  Fused fused_pass(model);
  double best = 1e300, best_cpu = 0.0;
  for (int rep = 0; rep < repeats; ++rep) {
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock();
    Vec s(nv), beta_prev(nv), r_prev(nv), p(nv), beta(nv);
    for (long long k = 0; k < n; ++k) {
      Eigen::Map<const Vec> qk(&q[k * nv], nv), dqk(&dq[k * nv], nv), tk(&tau[k * nv], nv);
      if (fused) {
        fused_pass(model, data, qk, dqk, p, beta);
      } else {
        pinocchio::crba(model, data, qk);
        data.M.triangularView<Eigen::StrictlyLower>() =
            data.M.transpose().triangularView<Eigen::StrictlyLower>();
        pinocchio::computeCoriolisMatrix(model, data, qk, dqk);
        pinocchio::computeGeneralizedGravity(model, data, qk);
        p.noalias() = data.M * dqk;
        beta = data.g - data.C.transpose() * dqk;
      }
      if (k == 0) {
        s = p;
      } else {
        const double dt = t[k] - t[k - 1];
        Eigen::Map<const Vec> tprev(&tau[(k - 1) * nv], nv);
        s = (s + dt * (tprev - 0.5 * (beta_prev + beta) + 0.5 * r_prev + 0.5 * K * p)) /
            (1 + 0.5 * dt * K);
      }
      Eigen::Map<Vec> rk(&r[k * nv], nv);
      rk = K * (p - s);
      r_prev = rk;
      beta_prev = beta;
    }
    double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (el < best) {
      best = el;
      best_cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
    }
  }
  std::ofstream out(argv[3], std::ios::binary);
  out.write(reinterpret_cast<const char *>(r.data()), 8 * n * nv);
  std::printf("%.9f %.9f\n", best, best_cpu);
  return 0;
}
