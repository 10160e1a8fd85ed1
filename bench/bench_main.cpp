// stalk_bench: throughput of the DEM core on the corn-stalk tube (physics.md §3).
//
// Engine cases: the 828-sphere ring18 tube (ring + axial bonds, 1656 bonds) run elastic (strengths
// effectively infinite) from a seeded small random velocity field, contacts on, for a fixed number
// of steps; the same tube 4x and 16x longer; each with 1 and 2 OpenMP threads.
// Laboratory cases: one full default test each (core/lab.h: run_bending, run_compression, run_cutting
// with the default SpecimenSpec, MaterialSpec and protocol, whatever those defaults are), seed 1.
// `--cpus`: the machine's own capacity first (one line, case "cpus"): the 828-sphere tube on one
// thread pinned to each CPU the process may use in turn, and a cache-line ping-pong between the first
// two. On a virtual machine the vCPUs need not be equal (the development VM's second vCPU was at times
// 35 % slower than its first), and two threads cannot beat the sum of their cores' speeds: a speed-up
// measured against the fastest core is bounded by capacity_speedup = sum of rates / fastest rate.
// Prints one JSON line per case.
#include "core/bond_kernel.h"
#include "core/lab.h"
#include "core/seeding.h"
#include "core/specimen.h"

#include <CLI/CLI.hpp>
#include <omp.h>
#include <pthread.h>
#include <sched.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <random>
#include <string>
#include <thread>
#include <vector>

using namespace stalk;

namespace {

/// CPU time of the whole process [s] (all threads): unlike wall time, barely affected by other load
/// on the machine; with one thread it is the compute time of the case.
double process_cpu_seconds() {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

Simulation make_tube(double length_factor, std::uint64_t seed) {
    Simulation sim;
    SpecimenSpec spec;
    spec.length *= length_factor;
    spec.mass *= length_factor;
    StrengthSpec strength;
    strength.mean_compressive = strength.mean_tensile = strength.mean_shear = 1e30;  // elastic
    build_specimen(spec, BondMaterial{}, strength, seed, sim);
    std::mt19937_64 rng(derive_seed(seed, 1));
    std::normal_distribution<double> nd(0.0, 1e-3);  // 1 mm/s velocity noise: the bonds carry load
    for (std::size_t p = 0; p < sim.state.size(); ++p) sim.state.v[p] = Vec3(nd(rng), nd(rng), nd(rng));
    sim.options.contacts = true;
    sim.initialize();
    return sim;
}

/// Runs an engine case; prints its JSON line when `print`; returns the median time per step [us].
double engine_case(const std::string& name, double factor, int threads, int steps, bool step_loop, int repeat,
                   bool balance, bool print = true) {
    omp_set_num_threads(threads);
    Simulation sim = make_tube(factor, 7);
    sim.options.balance_threads = balance;
    auto advance = [&](int k) {
        if (step_loop) {
            for (int i = 0; i < k; ++i) sim.step();  // a parallel region per step
        } else {
            sim.run(static_cast<std::size_t>(k));  // one parallel region for all the steps
        }
    };
    advance(50);  // warm-up: neighbour list, caches
    // `repeat` timed runs of `steps` steps each, one after the other on the same tube: the fastest is
    // reported (what the code can do; other load on the machine only slows a run down), the median too
    std::vector<double> walls, cpus;
    for (int r = 0; r < repeat; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        const double c0 = process_cpu_seconds();
        advance(steps);
        walls.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        cpus.push_back(process_cpu_seconds() - c0);
    }
    const std::size_t fastest = static_cast<std::size_t>(std::min_element(walls.begin(), walls.end()) - walls.begin());
    const double s = walls[fastest], cpu = cpus[fastest];
    std::vector<double> sorted = walls;
    std::sort(sorted.begin(), sorted.end());
    const double median = sorted.size() % 2 ? sorted[sorted.size() / 2]
                                            : 0.5 * (sorted[sorted.size() / 2 - 1] + sorted[sorted.size() / 2]);
    if (!print) return 1e6 * median / steps;
    const double bonds = static_cast<double>(sim.bonds.intact_count());
    const double pairs = static_cast<double>(sim.contact_stats().active);
    std::printf(
        "{\"case\":\"%s\",\"particles\":%zu,\"bonds\":%.0f,\"threads\":%d,\"steps\":%d,\"seconds\":%.4f,"
        "\"time_per_step_us\":%.3f,\"particle_steps_per_s\":%.4g,\"bond_updates_per_s\":%.4g,"
        "\"contact_updates_per_s\":%.4g,\"ns_per_bond_update\":%.2f,\"cpu_us_per_step\":%.3f,"
        "\"kernel\":\"%s\",\"driver\":\"%s\",\"thread0_share\":%.3f,\"repeat\":%d,"
        "\"median_time_per_step_us\":%.3f}\n",
        name.c_str(), sim.state.size(), bonds, threads, steps, s, 1e6 * s / steps,
        sim.state.size() * static_cast<double>(steps) / s, bonds * steps / s, pairs * steps / s,
        1e9 * s / (bonds * steps), 1e6 * cpu / steps, to_string(bond_kernel_isa()).c_str(), step_loop ? "step" : "run",
        sim.team_bounds().size() > 1 ? sim.team_bounds()[1] : 1.0, repeat, 1e6 * median / steps);
    std::fflush(stdout);
    return 1e6 * median / steps;
}

bool pin_to(int cpu) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    return pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
}

/// Round trip of a cache line between CPUs a and b [us]: two pinned threads take turns on one atomic.
double ping_pong_us(int a, int b) {
    constexpr int kRounds = 100000;
    alignas(64) std::atomic<int> turn{0};
    std::atomic<bool> pinned{true};
    std::thread other([&] {
        if (!pin_to(b)) pinned = false;
        for (int i = 0; i < kRounds; ++i) {
            while (turn.load(std::memory_order_acquire) != 2 * i + 1) {
            }
            turn.store(2 * i + 2, std::memory_order_release);
        }
    });
    if (!pin_to(a)) pinned = false;
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < kRounds; ++i) {
        turn.store(2 * i + 1, std::memory_order_release);
        while (turn.load(std::memory_order_acquire) != 2 * i + 2) {
        }
    }
    const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    other.join();
    return pinned ? us / kRounds : NAN;
}

/// The "cpus" line: the tube on one thread pinned to each allowed CPU, and the ping-pong. The
/// caller's affinity is restored afterwards.
void cpu_capacity(int steps, int repeat) {
    cpu_set_t saved;
    if (sched_getaffinity(0, sizeof saved, &saved) != 0) {
        std::fprintf(stderr, "stalk_bench: --cpus: cannot read the CPU affinity\n");
        return;
    }
    std::vector<int> cpus;
    for (int c = 0; c < CPU_SETSIZE; ++c)
        if (CPU_ISSET(c, &saved)) cpus.push_back(c);
    std::vector<double> us;
    for (int c : cpus) {
        if (!pin_to(c)) {
            us.push_back(NAN);
            continue;
        }
        us.push_back(engine_case("tube", 1, 1, steps, false, repeat, true, false));
    }
    pthread_setaffinity_np(pthread_self(), sizeof saved, &saved);
    double rate_sum = 0, fastest = 0;
    for (double u : us)
        if (u > 0) rate_sum += 1 / u, fastest = std::max(fastest, 1 / u);
    const double rt = cpus.size() >= 2 ? ping_pong_us(cpus[0], cpus[1]) : NAN;
    pthread_setaffinity_np(pthread_self(), sizeof saved, &saved);
    auto number = [](double v, int digits) {  // JSON has no NaN: null for what could not be measured
        char b[32];
        if (!std::isfinite(v)) return std::string("null");
        std::snprintf(b, sizeof b, "%.*f", digits, v);
        return std::string(b);
    };
    std::printf("{\"case\":\"cpus\",\"cpus\":[");
    for (std::size_t k = 0; k < cpus.size(); ++k) std::printf("%s%d", k ? "," : "", cpus[k]);
    std::printf("],\"tube_us_per_step\":[");
    for (std::size_t k = 0; k < us.size(); ++k) std::printf("%s%s", k ? "," : "", number(us[k], 3).c_str());
    std::printf("],\"capacity_speedup\":%s,\"round_trip_us\":%s,\"steps\":%d,\"repeat\":%d}\n",
                number(fastest > 0 ? rate_sum / fastest : NAN, 3).c_str(), number(rt, 4).c_str(), steps, repeat);
    std::fflush(stdout);
}

/// One default laboratory test; wall seconds (best of `repeat`) and steps per second.
void lab_case(const std::string& name, int threads, int repeat) {
    omp_set_num_threads(threads);
    const SpecimenSpec spec;
    const MaterialSpec mat;
    const std::uint64_t seed = 1;
    double best = INFINITY, cpu_best = INFINITY;
    TestRun run;
    for (int r = 0; r < repeat; ++r) {
        const auto t0 = std::chrono::steady_clock::now();
        const double c0 = process_cpu_seconds();
        if (name == "bending") run = run_bending(spec, mat, BendingProtocol{}, seed);
        if (name == "compression") run = run_compression(spec, mat, CompressionProtocol{}, seed);
        if (name == "cutting") run = run_cutting(spec, mat, CuttingProtocol{}, seed);
        const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        best = std::min(best, s);
        cpu_best = std::min(cpu_best, process_cpu_seconds() - c0);
    }
    // peak force printed in full: equal digits at 1 and 2 threads show the run is thread-count independent
    std::printf(
        "{\"case\":\"%s\",\"particles\":%zu,\"threads\":%d,\"repeat\":%d,\"seconds\":%.4f,\"steps\":%zu,"
        "\"steps_per_s\":%.1f,\"time_per_step_us\":%.3f,\"cpu_seconds\":%.4f,\"dt\":%.6g,\"peak_force\":%.17g,"
        "\"breaks\":%zu,\"kernel\":\"%s\"}\n",
        name.c_str(), run.specimen.particles, threads, repeat, best, run.steps, run.steps / best, 1e6 * best / run.steps,
        cpu_best, run.dt, run.peak_force, run.breaks.size(), to_string(bond_kernel_isa()).c_str());
    std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"stalk_bench: DEM core throughput on the corn-stalk tube"};
    int steps = 4000;
    std::vector<std::string> only;
    std::vector<int> thread_counts{1, 2};
    app.add_option("--steps", steps, "steps per engine case on the 828-sphere tube (longer tubes scale it down)")
        ->check(CLI::PositiveNumber);
    int repeat = 1;
    app.add_option("--case", only, "run only these cases (tube, tube4, tube16, bending, compression, cutting)")
        ->check(CLI::IsMember({"tube", "tube4", "tube16", "bending", "compression", "cutting"}));
    app.add_option("--repeat", repeat,
                   "run each case this many times and report the fastest (engine cases: consecutive runs of "
                   "--steps steps on the same tube, the median is printed too)")
        ->check(CLI::PositiveNumber);
    bool step_loop = false;
    app.add_flag("--step-loop", step_loop,
                 "engine cases: call Simulation::step() per step (a parallel region each) instead of one "
                 "Simulation::run() over all steps");
    bool no_balance = false;
    app.add_flag("--no-balance", no_balance,
                 "engine cases: keep equal thread shares (Simulation options.balance_threads off)");
    app.add_option("--threads", thread_counts, "OpenMP thread counts to run (default 1 2)");
    std::string isa;
    app.add_option("--kernel", isa, "force the bond/particle kernel variant (portable, avx2_fma, avx512; default: best)")
        ->check(CLI::IsMember({"portable", "avx2_fma", "avx512"}));
    bool cpus = false;
    app.add_flag("--cpus", cpus,
                 "first measure each allowed CPU on its own (the tube, one pinned thread) and a cache-line "
                 "round trip between the first two: one JSON line, case \"cpus\"");
    CLI11_PARSE(app, argc, argv);
    if (!isa.empty()) {
        const BondKernelIsa v = isa == "avx512"     ? BondKernelIsa::Avx512
                                : isa == "avx2_fma" ? BondKernelIsa::Avx2Fma
                                                    : BondKernelIsa::Portable;
        if (!bond_kernel_isa_supported(v)) {
            std::fprintf(stderr, "stalk_bench: --kernel %s is not supported by this CPU\n", isa.c_str());
            return 2;
        }
        set_bond_kernel_isa(v);
    }
    auto wanted = [&](const std::string& c) {
        return only.empty() || std::find(only.begin(), only.end(), c) != only.end();
    };
    if (cpus) cpu_capacity(steps, repeat);
    for (int threads : thread_counts) {
        if (wanted("tube")) engine_case("tube", 1, threads, steps, step_loop, repeat, !no_balance);
        if (wanted("tube4")) engine_case("tube4", 4, threads, std::max(1, steps / 4), step_loop, repeat, !no_balance);
        if (wanted("tube16")) engine_case("tube16", 16, threads, std::max(1, steps / 16), step_loop, repeat, !no_balance);
        for (const char* test : {"bending", "compression", "cutting"})
            if (wanted(test)) lab_case(test, threads, repeat);
    }
    return 0;
}
