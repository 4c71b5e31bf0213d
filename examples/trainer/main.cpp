// lrft_trainer: the reference trainer of LifeLong-RFT (docs/experiments.md): pretraining, then
// SFT versus RFT on one suite of the simulator, multi-task and continual learning, results in a
// run directory. The logic lives in the headers beside this file (experiment.hpp is the entry).
//
//     lrft_trainer --out DIR [--protocol full] [--ablation no_qacr] [--quiet] ...
//
// Exit status: 0 done, 1 a file or input error (named), 2 a usage error, 3 stopped by
// --stop-after-steps (rerun the same command to continue); cli/guard.hpp maps the errors to
// these statuses.

#include "cli/guard.hpp"
#include "trainer/experiment.hpp"

#include <Eigen/Core>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

namespace {

double process_cpu_seconds() {
  return static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
}

std::string load_average() {
  std::ifstream in("/proc/loadavg");
  std::string a, b, c;
  if (in >> a >> b >> c) return a + " " + b + " " + c;
  return "unknown";
}

}  // namespace

int main(int argc, char** argv) {
  using namespace lrft::examples::trainer;
  Eigen::setNbThreads(1);
  // Eigen splits the inner dimension of a large matrix product into blocks sized from the cache
  // sizes the CPU reports (the policy's weight gradients sum over more rows than one block), and
  // the split sets the order of the sums, hence their rounding. Fixed sizes (those the 2-core
  // AMD EPYC VMs of docs/experiments.md report) make a run's numbers the same on any x86-64
  // machine for the same binary and flags, whatever its caches.
  Eigen::setCpuCacheSizes(32 * 1024, 512 * 1024, 16 * 1024 * 1024);
  const std::vector<std::string> args(argv + 1, argv + argc);
  RunFlags flags;
  TrainerOptions options;
  const int parsed = lrft::cli::guarded(std::cerr, {"lrft_trainer", kTrainerUsage, ""}, [&] {
    options = parse_options(args, flags);
    return 0;
  });
  if (parsed != 0) return parsed;
  if (flags.help) {
    std::cout << kTrainerUsage;
    return 0;
  }
  const auto wall0 = std::chrono::steady_clock::now();
  const double cpu0 = process_cpu_seconds();
  return lrft::cli::guarded(std::cerr, {"lrft_trainer", "", ""}, [&] {
    Experiment experiment(options, flags, std::cerr);
    const auto results = experiment.run();
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    const double cpu = process_cpu_seconds() - cpu0;
    const std::string load = load_average();
    lrft::core::write_json_file(
        experiment.directory().root() / "timing.json",
        {{"wall_seconds", wall}, {"cpu_seconds", cpu}, {"load_average", load}});
    const auto& root = experiment.directory().root();
    std::cout << "results: " << (root / "results.json").string() << "\n";
    std::cout << "plots:   " << root.string() << "/*.svg\n";
    if (results.contains("multitask")) {
      std::cout << "multi-task mean success (+- standard error over the episodes):";
      for (const auto& [m, v] : results["multitask"]["mean"].items()) {
        char cell[64];
        std::snprintf(cell, sizeof cell, " %s %.3f +- %.3f", m.c_str(), v.get<double>(),
                      results["multitask"]["standard_error"][m].get<double>());
        std::cout << cell;
      }
      std::cout << "\n";
    }
    for (const auto& [m, v] : results["methods"].items()) {
      std::cout << "continual " << m << ": FWT " << v["fwt"].get<double>() << " NBT "
                << v["nbt"].get<double>() << " AUC " << v["auc"].get<double>() << "\n";
    }
    std::cout << "this invocation: wall " << wall << " s, process CPU " << cpu
              << " s, load average " << load << "\n";
    return 0;
  });
}
