// The momentum residual from Pinocchio's C++ API, one sample at a time (the peer of
// benchmarks/bench_residual.py): p = M(q) dq (crba), beta = g - C(q, dq)^T dq
// (computeCoriolisMatrix, computeGeneralizedGravity), the trapezoid recursion of
// tests/conftest.py pin_reference_residual.
// Usage: bench_residual_pinocchio MODEL.bin DATA.bin OUT.bin K repeats
//   DATA.bin: int64 n, int64 nv, then t[n], q[n*nv], dq[n*nv], tau[n*nv] (float64, row-major)
//   prints the best wall time over `repeats` runs and the CPU time of that run, in seconds;
//   writes r[n*nv] to OUT.bin.
#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <vector>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/serialization.hpp>

int main(int argc, char **argv) {
  if (argc != 6) return 2;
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
  using Vec = Eigen::VectorXd;
  double best = 1e300, best_cpu = 0.0;
  for (int rep = 0; rep < repeats; ++rep) {
    auto t0 = std::chrono::steady_clock::now();
    std::clock_t c0 = std::clock();
    Vec s(nv), beta_prev(nv), r_prev(nv);
    for (long long k = 0; k < n; ++k) {
      Eigen::Map<const Vec> qk(&q[k * nv], nv), dqk(&dq[k * nv], nv), tk(&tau[k * nv], nv);
      pinocchio::crba(model, data, qk);
      data.M.triangularView<Eigen::StrictlyLower>() =
          data.M.transpose().triangularView<Eigen::StrictlyLower>();
      pinocchio::computeCoriolisMatrix(model, data, qk, dqk);
      pinocchio::computeGeneralizedGravity(model, data, qk);
      Vec p = data.M * dqk;
      Vec beta = data.g - data.C.transpose() * dqk;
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
