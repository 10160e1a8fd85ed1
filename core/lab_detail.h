// Internal pieces shared by the three laboratory tests (not part of the public API).
#pragma once

#include "core/lab.h"
#include "core/vtk_writer.h"

#include <chrono>
#include <memory>

namespace stalk::detail {

/// Build the specimen into a fresh simulation with the run options and the materials.
Simulation make_specimen_simulation(const SpecimenSpec& spec, const MaterialSpec& mat, std::uint64_t seed,
                                    const RunOptions& opt, SpecimenInfo& info);

/// The bending rig: supports (tools 0, 1) under the specimen, the anvil (tool 2) above mid-span, raised
/// by the seating offset; sets the protocol's gravity.
void add_bending_tools(Simulation& sim, const SpecimenSpec& spec, const MaterialSpec& mat, const BendingProtocol& p);

/// Extents of a cross-section (group) of particle centres, plus one sphere diameter.
struct SectionShape {
    double height = 0, width = 0;   ///< z and y extents [m]
    double centroid_z = 0;          ///< [m]
    double ovalisation() const {
        const double hi = std::max(height, width), lo = std::min(height, width);
        return hi + lo > 0 ? (hi - lo) / (hi + lo) : 0.0;
    }
};
SectionShape section_shape(const ParticleState& s, int group);

/// Highest top and lowest bottom of the particles' surfaces [m].
double top_surface(const ParticleState& s);
double bottom_surface(const ParticleState& s);

/// Writes a VTK series (particles + intact bonds) every `every` steps into a folder.
class VtkRecorder {
   public:
    VtkRecorder(const std::filesystem::path& dir, std::size_t every);
    void maybe_write(const Simulation& sim, bool force = false);

   private:
    std::filesystem::path dir_;
    std::size_t every_ = 0, frame_ = 0, last_step_ = static_cast<std::size_t>(-1);
    std::unique_ptr<PvdSeries> particles_, bonds_;
};

/// Samples, energy and bookkeeping common to all tests.
struct RunTracker {
    TestRun run;
    std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
    void sample(Simulation& sim, double x, double force, int branch);
    /// Peak, kinetic ratio over the loading branch, breaks, energy, steps, wall time.
    void finish(Simulation& sim);
};

}  // namespace stalk::detail
