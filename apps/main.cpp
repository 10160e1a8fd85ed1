// stalk: command-line program of the corn-stalk DEM calibration toolkit.
//
//   stalk simulate --test bending|compression|cutting --out DIR [--config FILE] [--seed N] [--cov X]
//                  [--vtk-frames N] [--threads N] [--quiet]
//   stalk demo [--out DIR] [--config FILE] [--seed N] [--threads N] [--quiet]
//   stalk config [--out FILE] [--config FILE] [--seed N]
//   stalk make-reference [--out DIR] [--quiet]
//   stalk calibrate [--cov X] --out DIR [--config FILE] [--measurements DIR] [--resume] [--replay FILE] [--threads N] [--quiet]
//   stalk study --out DIR [--cov X] [--config FILE] [--measurements DIR] [--resume] [--replay FILE] [--threads N] [--quiet]
//   stalk convergence [--out DIR] [--config FILE] [--threads N] [--cov X] [--seeds 1 2 3] [--test T ...]
//   stalk report --in DIR [--quiet]
//   stalk measurements --in DIR [--json] [--quiet]
//   stalk diagnose --out DIR (--from CALIBRATION_DIR | --cov X [--replay FILE]) [--runs FILE ...] [--config FILE] [--measurements DIR] [--threads N] [--quiet]
//   stalk make-synthetic --out DIR [--truth FILE] [--effect NAME=VALUE ...] [--specimens N] [--first-seed S]
//                        [--noise F] [--noise-seed S] [--cov X] [--bending-travel M] [--compression-deflection F] [--config FILE]
//                        [--specimen-curves]
//   [mpirun -np K] stalk ensemble --out DIR [--from results.json] [--members N] [--base-seed S] [--cov X] [--config FILE]
//
// Exit codes: 0 success, 1 unexpected failure (I/O, internal), 2 bad input (command line, config,
// output folder), 3 the simulation blew up (stalk::SimulationBlowUp), 130 interrupted (SIGINT or
// SIGTERM: every running test stops at its next poll, within about 1 % of its run, and the unfinished
// results folder is removed; a calibration keeps its finished evaluations for --resume).
#include "apps/commands.h"
#include "apps/config.h"
#include "apps/report.h"
#include "uq/mpi_env.h"
#include "apps/run_output.h"
#include "calib/measured_data.h"
#include "calib/measured_reference.h"
#include "core/atomic_file.h"
#include "core/lab.h"

#include <CLI/CLI.hpp>
#include <omp.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <optional>
#include <string>

namespace fs = std::filesystem;
using namespace stalk;
using stalk::app::UsageError;

namespace {

constexpr int kExitOk = 0, kExitFailure = 1, kExitBadInput = 2, kExitBlowUp = 3, kExitInterrupted = 130;

/// SIGINT/SIGTERM: sets the flag every laboratory test polls (RunOptions::cancel); the run unwinds
/// with stalk::Cancelled and the unfinished results folder is removed by its destructor.
extern "C" void on_signal(int) { stalk::app::g_stop_requested = true; }

/// Options every command shares.
struct Common {
    std::string config;  ///< "" = defaults
    std::string out;
    std::uint64_t seed = 0;
    CLI::Option* seed_opt = nullptr;
    bool quiet = false;
    int threads = 0;  ///< OpenMP threads of the run; 0 = the OpenMP default (OMP_NUM_THREADS)
};

void add_threads(CLI::App* cmd, Common& c) {
    cmd->add_option("--threads", c.threads, "OpenMP threads (0 = OMP_NUM_THREADS or all cores); results do not depend on it")
        ->check(CLI::NonNegativeNumber)
        ->capture_default_str();
}

void add_common(CLI::App* cmd, Common& c, bool with_config, const std::string& out_help) {
    if (with_config) {
        cmd->add_option("--config", c.config, "study configuration (JSON; absent keys take their defaults)")
            ->check(CLI::ExistingFile);
        c.seed_opt = cmd->add_option("--seed", c.seed, "random seed of the bond strengths (overrides the config)");
    }
    cmd->add_option("--out", c.out, out_help);
    cmd->add_flag("--quiet,-q", c.quiet, "no progress output");
}

/// The configuration after the command-line overrides, validated.
StudyConfig effective_config(const Common& c, std::optional<double> cov = {}) {
    StudyConfig cfg = load_config(c.config);
    if (c.seed_opt && c.seed_opt->count()) cfg.seed = c.seed;
    if (cov) {
        cfg.material.strength.cov_compressive = cfg.material.strength.cov_tensile = cfg.material.strength.cov_shear =
            *cov;
    }
    validate_config(cfg, c.config);
    return cfg;
}

/// A single updating progress line on stderr: "[ 42%] bending: loading  12.3 s".
class Progress {
   public:
    Progress(bool enabled, std::string label) : enabled_(enabled), tty_(::isatty(2)), label_(std::move(label)) {}
    void operator()(double fraction, const std::string& status) {
        if (!enabled_) return;
        const int pct = std::clamp(static_cast<int>(fraction * 100.0), 0, 100);
        if (pct == last_pct_ && status == last_status_) return;
        if (!tty_ && pct / 10 == last_pct_ / 10 && status == last_status_) return;  // logs: every 10 %
        last_pct_ = pct;
        last_status_ = status;
        const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
        char line[160];
        std::snprintf(line, sizeof line, "[%3d%%] %s: %-10s %7.1f s", pct, label_.c_str(), status.c_str(), t);
        if (tty_)
            std::fprintf(stderr, "\r%s\033[K", line);
        else
            std::fprintf(stderr, "%s\n", line);
        std::fflush(stderr);
        open_ = tty_;
    }
    void done() {
        if (open_) std::fputc('\n', stderr);
        open_ = false;
    }
    ~Progress() { done(); }

   private:
    bool enabled_, tty_, open_ = false;
    std::string label_, last_status_;
    int last_pct_ = -1;
    std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

std::string command_line(int argc, char** argv) {
    std::string s;
    for (int i = 0; i < argc; ++i) s += (i ? " " : "") + std::string(argv[i]);
    return s;
}

/// Run one test of `cfg` into the results folder `out`; returns the run (and prints nothing).
TestRun run_test(const std::string& test, const StudyConfig& cfg, const Common& c, std::size_t vtk_frames,
                 const std::string& command) {
    app::ResultsDir dir(c.out);
    if (c.threads > 0) omp_set_num_threads(c.threads);
    RunOptions opt = cfg.run;
    opt.vtk_frames = vtk_frames;
    if (vtk_frames > 0) opt.vtk_dir = dir.tmp() / "vtk";
    Progress progress(!c.quiet, test);
    opt.cancel = &app::g_stop_requested;
    opt.progress = [&](double f, const std::string& status) { progress(f, status); };
    TestRun run;
    try {
        if (test == "bending")
            run = run_bending(cfg.specimen, cfg.material, cfg.bending, cfg.seed, opt);
        else if (test == "compression")
            run = run_compression(cfg.specimen, cfg.material, cfg.compression, cfg.seed, opt);
        else
            run = run_cutting(cfg.specimen, cfg.material, cfg.cutting, cfg.seed, opt);
    } catch (const std::invalid_argument& e) {
        progress.done();
        // checks the laboratory makes only once the specimen exists (e.g. span < specimen length)
        throw config_error_from_core(c.config, e.what(), cfg);
    }
    progress(1.0, "writing");
    progress.done();
    app::write_run_outputs(dir.tmp(), run, cfg, app::RunProvenance{c.config, command}, vtk_frames);
    dir.commit();
    return run;
}

int cmd_simulate(const Common& c, const std::string& test, std::size_t vtk_frames, std::optional<double> cov,
                 const std::string& command) {
    const StudyConfig cfg = effective_config(c, cov);
    const TestRun run = run_test(test, cfg, c, vtk_frames, command);
    std::cout << app::run_summary(run, c.out) << std::flush;
    return kExitOk;
}

int cmd_demo(const Common& c, const std::string& command) {
    const StudyConfig cfg = effective_config(c);
    const SpecimenSpec& s = cfg.specimen;
    const BendingProtocol& b = cfg.bending;
    std::cout << "stalk demo: three-point bending of a virtual corn-stalk internode\n"
              << "  specimen   hollow tube of bonded spheres, layout " << to_string(s.layout) << ", D = "
              << s.diameter * 1e3 << " mm, L = " << s.length * 1e3 << " mm, m = " << s.mass * 1e3 << " g\n"
              << "  bonds      Timoshenko beams, E = " << cfg.material.bond.youngs_modulus / 1e9
              << " GPa; strengths S_C/S_T/S_S = " << cfg.material.strength.mean_compressive / 1e6 << "/"
              << cfg.material.strength.mean_tensile / 1e6 << "/" << cfg.material.strength.mean_shear / 1e6
              << " MPa (uncalibrated starting values)\n"
              << "  test       supports " << b.span * 1e3 << " mm apart; the anvil moves down "
              << b.end_displacement * 1e3 << " mm at " << b.speed << " m/s" << (b.unload ? " and back up" : "")
              << "\n"
              << std::flush;
    const TestRun run = run_test("bending", cfg, c, 50, command);
    std::cout << app::run_summary(run, c.out);
    std::cout << "What was written to " << c.out << ":\n"
              << "  curve.csv    anvil force [N] against anvil displacement [m], loading and unloading\n"
              << "  breaks.csv   every bond failure: time, bond, particles, position, mode\n"
              << "  run.json     the full configuration, energy account, break counts, qualitative numbers\n"
              << "  vtk/         particles.pvd and bonds.pvd: open them in ParaView to watch the test\n"
              << "Next: `stalk config --out my.json`, edit it, `stalk simulate --test compression --config my.json"
                 " --out results/compression`.\n";
    return kExitOk;
}

int cmd_config(const Common& c) {
    const StudyConfig cfg = effective_config(c);
    const std::string text = to_json(cfg).dump(2) + "\n";
    if (c.out.empty()) {
        std::cout << text;
    } else {
        write_file_atomically(c.out, [&](std::ostream& os) { os << text; });
        if (!c.quiet) std::cerr << "wrote " << c.out << '\n';
    }
    return kExitOk;
}

int cmd_make_reference(const Common& c) {
    const fs::path dir = c.out;
    fs::create_directories(dir);
    write_curve_csv(dir / "bending.csv", make_reference_bending());
    write_curve_csv(dir / "compression.csv", make_reference_compression());
    if (!c.quiet) {
        std::cout << "wrote " << (dir / "bending.csv").string() << " and " << (dir / "compression.csv").string()
                  << " (reconstructed reference curves, generator defaults)\n";
        if (!fs::exists(dir / "set.json"))
            std::cout << "note: " << (dir / "set.json").string()
                      << " does not exist; the curves form a measured set only with it (see measurements/cornstalk)\n";
    }
    return kExitOk;
}

}  // namespace

int main(int argc, char** argv) {
    stalk::MpiSession mpi(argc, argv);  // initialises MPI only under mpirun/srun
    CLI::App cli{"stalk " STALK_VERSION ": DEM model of a corn-stalk internode and its virtual laboratory"};
    cli.set_version_flag("--version", STALK_VERSION);
    cli.require_subcommand(1);

    Common sim_c, demo_c, config_c, ref_c;
    std::string test;
    std::size_t vtk_frames = 50;
    double cov = 0;

    CLI::App* sim = cli.add_subcommand("simulate", "run one laboratory test and write its results folder");
    add_common(sim, sim_c, true, "results folder (written atomically; a previous results folder is replaced)");
    sim->get_option("--out")->required();
    sim->add_option("--test", test, "which test")->required()->check(CLI::IsMember({"bending", "compression", "cutting"}));
    sim->add_option("--vtk-frames", vtk_frames, "VTK frames over the run into DIR/vtk (0 = none)")->capture_default_str();
    add_threads(sim, sim_c);
    CLI::Option* cov_opt =
        sim->add_option("--cov", cov, "CoV of all three bond strengths (overrides the config)")->check(CLI::Range(0.0, 3.0));

    CLI::App* demo = cli.add_subcommand("demo", "run the default bending test with a VTK series and explain it");
    demo_c.out = "demo";
    add_common(demo, demo_c, true, "results folder (default: demo)");
    add_threads(demo, demo_c);

    CLI::App* config = cli.add_subcommand("config", "write the full configuration (defaults filled in)");
    add_common(config, config_c, true, "output file (default: standard output)");

    CLI::App* ref = cli.add_subcommand("make-reference",
                                       "regenerate the reconstructed reference curves bending.csv and compression.csv");
    ref_c.out = "measurements/cornstalk";
    add_common(ref, ref_c, false, "measured-set folder (default: measurements/cornstalk; set.json is left as is)");

    app::CalibrateArgs cal_a, study_a, conv_a;
    double cal_cov = 0, study_cov = 0;
    auto add_cal = [](CLI::App* cmd, app::CalibrateArgs& a, bool resume) {
        cmd->add_option("--config", a.config, "study configuration (JSON; absent keys take their defaults)")->check(CLI::ExistingFile);
        cmd->add_option("--out", a.out, "results folder")->required();
        cmd->add_option("--threads", a.threads, "OpenMP threads (0 = default); results do not depend on it")->check(CLI::NonNegativeNumber);
        cmd->add_flag("--quiet,-q", a.quiet, "no progress output");
        if (resume) {
            cmd->add_option("--measurements", a.measurements, "measured set folder (default: the config's /measurements)")
                ->check(CLI::ExistingDirectory);
            cmd->add_flag("--resume", a.resume, "continue from DIR's history without repeating an evaluation");
            cmd->add_option("--replay", a.replay,
                            "another run's evaluation history (e.g. a diagnose folder's calibration_history.jsonl): its "
                            "evaluations made with the same inputs are copied into DIR's history and not run again")
                ->check(CLI::ExistingFile);
        }
    };
    CLI::App* cal = cli.add_subcommand("calibrate", "recalibrate the mean bond strengths at one CoV against all three tests");
    add_cal(cal, cal_a, true);
    CLI::Option* cal_cov_opt =
        cal->add_option("--cov", cal_cov, "coefficient of variation of the three strengths (default: the config's "
                                          "/material/strength CoV, which must then be one value)")
            ->check(CLI::Range(0.0, 1.0));
    CLI::App* study = cli.add_subcommand("study", "calibrate every CoV of /calibration/covs and write the comparison table");
    add_cal(study, study_a, true);
    CLI::Option* study_cov_opt = study->add_option("--cov", study_cov, "run only this CoV")->check(CLI::Range(0.0, 1.0));
    app::EnsembleArgs ens_a;
    double ens_cov = 0;
    CLI::App* ens = cli.add_subcommand("ensemble", "N seeds of each test at given parameters: bands, statistics, scatter test (MPI-aware)");
    ens->add_option("--config", ens_a.config, "study configuration (JSON)")->check(CLI::ExistingFile);
    ens->add_option("--out", ens_a.out, "results folder")->required();
    ens->add_option("--from", ens_a.from, "a calibration results folder or its results.json (default: the config's strengths)")->check(CLI::ExistingPath);
    ens->add_option("--measurements", ens_a.measurements, "measured set folder (grid and comparison)")->check(CLI::ExistingDirectory);
    ens->add_option("--members", ens_a.members, "number of seeds")->check(CLI::Range(2, 100000))->capture_default_str();
    ens->add_option("--base-seed", ens_a.base_seed, "member seeds are derived from it")->capture_default_str();
    CLI::Option* ens_cov_opt = ens->add_option("--cov", ens_cov, "CoV (overrides the source)")->check(CLI::Range(0.0, 1.0));
    ens->add_option("--threads", ens_a.threads, "OpenMP threads per rank (0 = default)")->check(CLI::NonNegativeNumber);
    ens->add_flag("--quiet,-q", ens_a.quiet, "no progress output");
    app::ReportArgs rep_a;
    CLI::App* rep = cli.add_subcommand("report", "plots (PNG, SVG) and a Markdown + HTML summary of a results folder");
    rep->add_option("--in", rep_a.in, "results folder of calibrate, study, ensemble or diagnose")->required();
    rep->add_flag("--quiet,-q", rep_a.quiet, "no output but errors");
    CLI::App* conv = cli.add_subcommand("convergence", "is the loading quasi-static? each test at its speed and at half of it");
    add_cal(conv, conv_a, false);
    conv->get_option("--out")->required(false);
    double conv_cov = 0;
    CLI::Option* conv_cov_opt =
        conv->add_option("--cov", conv_cov, "CoV of all three bond strengths (default: the config's)")->check(CLI::Range(0.0, 1.0));
    conv->add_option("--seeds", conv_a.seeds, "seeds (default: the config's /calibration/seeds)");
    conv->add_option("--test", conv_a.tests, "only these tests")->check(CLI::IsMember({"bending", "compression", "cutting"}));

    app::DiagnoseArgs diag_a;
    double diag_cov = 0;
    CLI::App* diag = cli.add_subcommand("diagnose", "trace the calibration residual to a missing effect, add it, report before/after");
    diag->add_option("--from", diag_a.from, "calibration results folder (or its results.json)")->check(CLI::ExistingPath);
    diag->add_option("--config", diag_a.config, "study configuration (default: the calibration's)")->check(CLI::ExistingFile);
    diag->add_option("--measurements", diag_a.measurements, "measured set folder (default: the calibration's)")->check(CLI::ExistingDirectory);
    diag->add_option("--out", diag_a.out, "results folder (written atomically)")->required();
    CLI::Option* diag_cov_opt = diag->add_option("--cov", diag_cov, "end to end without --from: calibrate at this CoV first")->check(CLI::Range(0.0, 1.0));
    diag->add_option("--replay", diag_a.replay,
                     "end to end: a calibration history (calibrate's history.jsonl, a diagnose folder's "
                     "calibration_history.jsonl, or OUT.calibration_history.jsonl, which a stopped end-to-end run "
                     "leaves beside its folder) whose evaluations made with the same inputs are not run again")
        ->check(CLI::ExistingFile);
    diag->add_option("--runs", diag_a.runs,
                     "diagnosis simulations to reuse (repeatable): another diagnose folder's diagnosis_runs.jsonl; "
                     "those made with the same configuration, data and CoV are not run again (a stopped run's, "
                     "OUT.diagnosis_runs.jsonl beside its folder, is reused without it)")
        ->check(CLI::ExistingFile);
    diag->add_option("--threads", diag_a.threads, "OpenMP threads (0 = default); results do not depend on it")->check(CLI::NonNegativeNumber);
    diag->add_flag("--quiet,-q", diag_a.quiet, "no progress output");
    app::SyntheticArgs syn_a;
    double syn_cov = 0;
    CLI::App* syn = cli.add_subcommand("make-synthetic", "a measured set made by the model (hidden effects, noise) for testing the toolkit");
    syn->add_option("--config", syn_a.config, "configuration: strengths, specimen, protocols")->check(CLI::ExistingFile);
    syn->add_option("--out", syn_a.out, "measured set folder to write")->required();
    syn->add_option("--truth", syn_a.truth_out, "file for what made the data (kept apart from them)");
    syn->add_option("--effect", syn_a.effects, "hidden effect NAME=VALUE (repeatable), e.g. compliance=5e-6");
    syn->add_option("--specimens", syn_a.specimens, "simulated specimens")->check(CLI::Range(2, 1000))->capture_default_str();
    syn->add_option("--first-seed", syn_a.first_seed, "specimen seeds first-seed, first-seed+1, ...")->capture_default_str();
    syn->add_option("--noise", syn_a.noise, "measurement noise sd, fraction of the peak")->check(CLI::Range(0.0, 0.99))->capture_default_str();
    syn->add_option("--noise-seed", syn_a.noise_seed, "seed of the noise")->capture_default_str();
    CLI::Option* syn_cov_opt = syn->add_option("--cov", syn_cov, "CoV of the strengths (default: the config's)")->check(CLI::Range(0.0, 1.0));
    syn->add_option("--bending-travel", syn_a.bending_travel, "bending curve end [m]")->check(CLI::PositiveNumber)->capture_default_str();
    syn->add_option("--compression-deflection", syn_a.compression_deflection, "compression curve end [fraction of D]")
        ->check(CLI::Range(0.01, 0.9))->capture_default_str();
    syn->add_flag("--specimen-curves", syn_a.specimen_curves,
                  "one curve file per specimen (each with its own noise) instead of their mean; set.json lists them");
    syn->add_option("--threads", syn_a.threads, "OpenMP threads (0 = default)")->check(CLI::NonNegativeNumber);
    syn->add_flag("--quiet,-q", syn_a.quiet, "no progress output");

    app::MeasurementsArgs meas_a;
    CLI::App* meas = cli.add_subcommand("measurements", "check a measured set and say what it holds (rows, specimens, scatter, its correlation)");
    meas->add_option("--in", meas_a.in, "measured set folder (holds set.json)")->required()->check(CLI::ExistingDirectory);
    meas->add_flag("--json", meas_a.json, "print the summary as JSON");
    meas->add_flag("--quiet,-q", meas_a.quiet, "no output but errors: only check the set (exit 0 or 2)");

    try {
        cli.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        const int rc = cli.exit(e);
        return rc == 0 ? kExitOk : kExitBadInput;
    }

    const std::string command = command_line(argc, argv);
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    try {
        if (*sim)
            return cmd_simulate(sim_c, test, vtk_frames, cov_opt->count() ? std::optional<double>(cov) : std::nullopt,
                                command);
        if (*demo) return cmd_demo(demo_c, command);
        if (*config) return cmd_config(config_c);
        if (*ref) return cmd_make_reference(ref_c);
        if (*cal) {
            cal_a.command = command;
            if (cal_cov_opt->count()) cal_a.cov = cal_cov;
            return app::cmd_calibrate(cal_a);
        }
        if (*study) {
            study_a.command = command;
            if (study_cov_opt->count()) study_a.cov = study_cov;
            return app::cmd_study(study_a);
        }
        if (*rep) return app::cmd_report(rep_a);
        if (*meas) return app::cmd_measurements(meas_a);
        if (*diag) {
            diag_a.command = command;
            if (diag_cov_opt->count()) diag_a.cov = diag_cov;
            return app::cmd_diagnose(diag_a);
        }
        if (*syn) {
            syn_a.command = command;
            if (syn_cov_opt->count()) syn_a.cov = syn_cov;
            return app::cmd_make_synthetic(syn_a);
        }
        if (*ens) {
            ens_a.command = command;
            if (ens_cov_opt->count()) ens_a.cov = ens_cov;
            return app::cmd_ensemble(ens_a);
        }
        if (*conv) {
            conv_a.command = command;
            if (*conv_cov_opt) conv_a.cov = conv_cov;
            return app::cmd_convergence(conv_a);
        }
    } catch (const Cancelled&) {
        std::cerr << "\ninterrupted: the unfinished results were not written (anything kept is named above)\n";
        return kExitInterrupted;
    } catch (const InputError& e) {
        std::cerr << "error: " << e.what() << '\n';
        return kExitBadInput;
    } catch (const ConfigError& e) {
        std::cerr << "error: " << e.what() << '\n';
        return kExitBadInput;
    } catch (const UsageError& e) {
        std::cerr << "error: " << e.what() << '\n';
        return kExitBadInput;
    } catch (const SimulationBlowUp& e) {
        std::cerr << "error: the simulation blew up: " << e.what() << '\n'
                  << "  (try a smaller /simulation/time_step_fraction, more damping or a lower tool speed)\n";
        return kExitBlowUp;
    } catch (const std::invalid_argument& e) {
        std::cerr << "error: " << e.what() << '\n';
        return kExitBadInput;
    } catch (const std::exception& e) {
        std::cerr << "error: " << e.what() << '\n';
        return kExitFailure;
    }
    return kExitFailure;
}
