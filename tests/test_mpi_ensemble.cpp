// MPI reproducibility: the tiny ensemble (uq/tools/tiny_ensemble.h) run by the driver
// stalk_mpi_ensemble_check under `mpirun -np 2` and `-np 3` (members split k % K over the ranks,
// gathered in member order) is bitwise identical to the same ensemble computed in this process
// without MPI, and to the driver started without mpirun.
//
// The driver is found by (first that applies): the STALK_MPI_CHECK environment variable, the
// compile definition STALK_MPI_CHECK_EXE, or <build>/uq/stalk_mpi_ensemble_check next to this
// test's <build>/tests/ directory.
#include "uq/ensemble_compare.h"
#include "uq/h5_store.h"
#include "uq/mpi_env.h"
#include "uq/tools/tiny_ensemble.h"

#include <catch2/catch.hpp>

#include <cstdio>
#include <cstdlib>

#include "tests/temp_dir.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

using namespace stalk;
namespace fs = std::filesystem;

namespace {
fs::path driver() {
    if (const char* e = std::getenv("STALK_MPI_CHECK")) return e;
#ifdef STALK_MPI_CHECK_EXE
    return STALK_MPI_CHECK_EXE;
#else
    return fs::read_symlink("/proc/self/exe").parent_path().parent_path() / "uq" / "stalk_mpi_ensemble_check";
#endif
}

std::string slurp(const fs::path& p) {
    std::ifstream in(p);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

/// Run `cmd` with output to `log`; returns the exit status (0 = success).
int run(const std::string& cmd, const fs::path& log) {
    return std::system((cmd + " > " + log.string() + " 2>&1").c_str());
}
}  // namespace

TEST_CASE("an ensemble split over MPI ranks is bitwise identical to the single-process run", "[mpi][slow]") {
    REQUIRE(mpi_size() == 1);  // this test process itself runs without MPI
    if (!mpi_compiled()) {
        // not a pass: exit code 77, which CTest reports as "skipped" (SKIP_RETURN_CODE in tests/CMakeLists.txt)
        std::fprintf(stderr, "stalk_uq built without MPI (libopenmpi-dev not found at configure time): test skipped\n");
        std::exit(77);
    }
    REQUIRE(std::system("command -v mpirun > /dev/null 2>&1") == 0);
    const fs::path exe = driver();
    INFO("driver " << exe);
    REQUIRE(fs::exists(exe));
    const testing::TempDir tmp("mpi_ensemble");
    const fs::path& dir = tmp.path;

    const testing::TinyEnsemble t = testing::tiny_ensemble(4);
    const EnsembleResult here = run_ensemble(t.lab, t.material, t.options);

    // the driver as a plain process
    REQUIRE(run(exe.string() + " " + (dir / "plain.h5").string(), dir / "plain.log") == 0);
    const StoredEnsemble plain = read_ensemble_h5(dir / "plain.h5");
    CHECK(plain.result.mpi_ranks == 1);
    CHECK(first_difference(here, plain.result) == "");

    for (int ranks : {2, 3}) {  // 3 ranks: an uneven split (members 0,3 | 1 | 2)
        const fs::path out = dir / ("np" + std::to_string(ranks) + ".h5");
        const fs::path log = dir / ("np" + std::to_string(ranks) + ".log");
        const std::string cmd = "mpirun --allow-run-as-root --oversubscribe -np " + std::to_string(ranks) + " " +
                                exe.string() + " " + out.string();
        const int rc = run(cmd, log);
        INFO(cmd << "\n" << slurp(log));
        REQUIRE(rc == 0);
        const StoredEnsemble s = read_ensemble_h5(out);
        CHECK(s.result.mpi_ranks == ranks);  // it really ran on `ranks` processes
        CHECK(first_difference(here, s.result) == "");
    }
}
