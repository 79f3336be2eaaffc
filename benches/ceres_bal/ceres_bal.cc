// Ceres 2.1 reference harness for BAL problems (the comparison for boresight's `adjust`).
//
// Same model and options as Ceres's examples/simple_bundle_adjuster.cc (Snavely residual,
// autodiff, Levenberg-Marquardt, no loss, default tolerances, max 50 iterations), run with
// SPARSE_SCHUR and DENSE_SCHUR on 1 and 2 threads. Reads plain or .bz2 files (via bzcat).
// Prints one line per configuration: solver, threads, initial/final cost, iterations, and the
// best and median wall time and the best process CPU time of Ceres::Solve over REPEATS runs
// (problem construction excluded).
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

struct Bal {
  int nc = 0, np = 0, no = 0;
  std::vector<int> cam, pt;
  std::vector<double> obs, params;
};

static bool ReadBal(const std::string& path, Bal* b) {
  bool bz = path.size() > 4 && path.substr(path.size() - 4) == ".bz2";
  FILE* f = bz ? popen(("bzcat '" + path + "'").c_str(), "r") : fopen(path.c_str(), "r");
  if (!f) return false;
  bool ok = fscanf(f, "%d %d %d", &b->nc, &b->np, &b->no) == 3;
  b->cam.resize(b->no);
  b->pt.resize(b->no);
  b->obs.resize(2 * b->no);
  for (int i = 0; ok && i < b->no; ++i)
    ok = fscanf(f, "%d %d %lf %lf", &b->cam[i], &b->pt[i], &b->obs[2 * i], &b->obs[2 * i + 1]) == 4;
  b->params.resize(9 * b->nc + 3 * b->np);
  for (size_t i = 0; ok && i < b->params.size(); ++i) ok = fscanf(f, "%lf", &b->params[i]) == 1;
  if (bz) pclose(f); else fclose(f);
  return ok;
}

struct SnavelyReprojectionError {
  SnavelyReprojectionError(double x, double y) : x(x), y(y) {}
  template <typename T>
  bool operator()(const T* const camera, const T* const point, T* residuals) const {
    T p[3];
    ceres::AngleAxisRotatePoint(camera, point, p);
    p[0] += camera[3];
    p[1] += camera[4];
    p[2] += camera[5];
    T xp = -p[0] / p[2];
    T yp = -p[1] / p[2];
    const T& l1 = camera[7];
    const T& l2 = camera[8];
    T r2 = xp * xp + yp * yp;
    T distortion = 1.0 + r2 * (l1 + l2 * r2);
    const T& focal = camera[6];
    residuals[0] = focal * distortion * xp - x;
    residuals[1] = focal * distortion * yp - y;
    return true;
  }
  double x, y;
};

int main(int argc, char** argv) {
  if (argc < 2) {
    fprintf(stderr, "usage: %s FILE [REPEATS]\n", argv[0]);
    return 2;
  }
  int repeats = argc > 2 ? atoi(argv[2]) : 1;
  Bal bal;
  if (!ReadBal(argv[1], &bal)) {
    fprintf(stderr, "cannot read %s\n", argv[1]);
    return 2;
  }
  struct Config { ceres::LinearSolverType type; const char* name; int threads; };
  Config configs[] = {{ceres::DENSE_SCHUR, "DENSE_SCHUR", 1}, {ceres::DENSE_SCHUR, "DENSE_SCHUR", 2},
                      {ceres::SPARSE_SCHUR, "SPARSE_SCHUR", 1}, {ceres::SPARSE_SCHUR, "SPARSE_SCHUR", 2}};
  for (const Config& c : configs) {
    std::vector<double> times, cpu;
    ceres::Solver::Summary summary;
    for (int rep = 0; rep < repeats; ++rep) {
      std::vector<double> params = bal.params;
      ceres::Problem problem;
      for (int i = 0; i < bal.no; ++i) {
        ceres::CostFunction* cf = new ceres::AutoDiffCostFunction<SnavelyReprojectionError, 2, 9, 3>(
            new SnavelyReprojectionError(bal.obs[2 * i], bal.obs[2 * i + 1]));
        problem.AddResidualBlock(cf, nullptr, &params[9 * bal.cam[i]], &params[9 * bal.nc + 3 * bal.pt[i]]);
      }
      ceres::Solver::Options options;
      options.linear_solver_type = c.type;
      options.num_threads = c.threads;
      options.max_num_iterations = 50;
      options.minimizer_progress_to_stdout = false;
      summary = ceres::Solver::Summary();
      std::clock_t c0 = std::clock();
      auto t0 = std::chrono::steady_clock::now();
      ceres::Solve(options, &problem, &summary);
      times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      cpu.push_back(double(std::clock() - c0) / CLOCKS_PER_SEC);
    }
    std::sort(times.begin(), times.end());
    std::sort(cpu.begin(), cpu.end());
    printf("ceres %s %-12s threads %d initial %.6e final %.6e iterations %d best_s %.4f median_s %.4f best_cpu_s %.2f %s\n",
           argv[1], c.name, c.threads, summary.initial_cost, summary.final_cost,
           (int)(summary.num_successful_steps + summary.num_unsuccessful_steps), times.front(),
           times[times.size() / 2], cpu.front(), ceres::TerminationTypeToString(summary.termination_type));
    fflush(stdout);
  }
  return 0;
}
