// Measured (laboratory) reference data the DEM model is calibrated against.
//
// Three laboratory tests on a corn stalk internode:
//   * three-point bending  -> force [N] vs anvil displacement [m]
//   * sideward compression -> force [N] vs deflection (fraction of diameter
//                             or [m]); loading and unloading branches
//   * dynamic cutting      -> a scalar, the cutting work [J] (mean +- sd)
//
// A "measured set" is a directory holding set.json (specimen facts, the list
// of tests, provenance) plus one CSV per curve. File formats are described in
// measurements/cornstalk/README.md. All values in these structs are SI.
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace stalk {

/// Bad measurement input (CSV or set.json). what() reads
/// `<file>:<line>: <field>: <rule>`, e.g.
/// `tests/data/x.csv:7: column 'force [N]': value 'abc' is not a number`
/// or `set.json: /tests/bending/file: missing` (":<line>" omitted when line is
/// 0, "<field>: " omitted when field is empty).
class InputError : public std::runtime_error {
public:
    InputError(std::string file, int line, std::string field, std::string rule);

    /// File the problem is in, as the path was given to the loader. Default: "".
    std::string file;
    /// 1-based line number in `file`; 0 if not applicable (JSON, whole file).
    int line = 0;
    /// Offending item: "column '<header>'" for CSV, a JSON pointer such as
    /// "/specimen/diameter/unit" for set.json; may be empty.
    std::string field;
    /// Violated rule in words, e.g. "value 'abc' is not a number", "missing".
    std::string rule;
};

/// One measured curve, SI units.
struct MeasuredCurve {
    /// Which test: "bending" or "compression". Default: "".
    std::string test;
    /// Name of the abscissa quantity as in the file header, lower case, e.g.
    /// "displacement" (bending) or "deflection" (compression). Default: "".
    std::string x_quantity;
    /// Name of the ordinate quantity, e.g. "force". Default: "".
    std::string y_quantity;
    /// SI unit of x: "m" (length) or "1" (dimensionless fraction, e.g.
    /// deflection / diameter; a file value of 35 % is stored as 0.35).
    /// Default: "m".
    std::string x_unit = "m";
    /// SI unit of y and y_sd: "N". Default: "N".
    std::string y_unit = "N";
    /// Abscissa values [x_unit]. Default: empty.
    std::vector<double> x;
    /// Ordinate values [N], same length as x. Default: empty.
    std::vector<double> y;
    /// Optional per-point standard deviation of y [N], >= 0; empty if the file
    /// has no sd column, else same length as x. Default: empty.
    std::vector<double> y_sd;
    /// Optional branch flag per point: 0 loading, 1 unloading (compression);
    /// loading points come first. Empty if the file has no branch column,
    /// else same length as x. Default: empty.
    std::vector<int> branch;
    /// Correlation length of the specimen-to-specimen scatter y_sd along the curve [x_unit], >= 0:
    /// the measured mean's deviations at two points of the same branch, dx apart, correlate as
    /// exp(-|dx| / length) (set.json: the curve entry's optional "sd_correlation_length", a
    /// quantity of the abscissa's dimension). 0 = independent from point to point. Default: 0.
    double sd_correlation_length = 0.0;
    /// Number of specimens y and y_sd come from [-], >= 0; 0 = the set's specimen count
    /// (SpecimenFacts::n_specimens). Set when the curve is built from single-specimen curves
    /// (set.json "specimens"). Default: 0.
    int n_specimens = 0;
    /// The single-specimen curves this mean curve was built from (calib/measured_specimens.h), each on its
    /// own abscissa, in the order given; empty when the set gives the mean curve itself. Default: empty.
    std::vector<MeasuredCurve> specimens;
    /// Path the curve was loaded from (as given), or "" if generated. Default: "".
    std::string source_file;
    /// Free-form metadata: "comments" (array of the '#' lines of the file,
    /// without the leading "# "), "columns" (original headers), anything from
    /// set.json's test entry. Default: null.
    nlohmann::json metadata;
};

/// One measured scalar (e.g. cutting work), SI units.
struct MeasuredScalar {
    /// Which test, e.g. "cutting". Default: "".
    std::string test;
    /// Quantity name, e.g. "cutting_work". Default: "".
    std::string quantity;
    /// SI unit of mean and sd, e.g. "J". Default: "".
    std::string unit;
    /// Mean over the specimens [unit]. Default: 0.
    double mean = 0.0;
    /// Sample standard deviation over the specimens [unit], >= 0. Default: 0.
    double sd = 0.0;
    /// Number of specimens the mean and sd come from [-], >= 1. Default: 0.
    int n_specimens = 0;
};

/// Geometry and state of the tested specimens (means over n_specimens).
struct SpecimenFacts {
    /// Mean outer stalk diameter [m]. Default: 0 (unset).
    double diameter_m = 0.0;
    /// Mean internode length [m]. Default: 0 (unset).
    double length_m = 0.0;
    /// Mean internode mass [kg]. Default: 0 (unset).
    double mass_kg = 0.0;
    /// Moisture content as a fraction (0.5168 for 51.68 %) [-]. Default: 0.
    double moisture_fraction = 0.0;
    /// Number of specimens (plants) the facts are averaged over [-]. Default: 0.
    int n_specimens = 0;
};

/// Everything measured for one material, as read from <dir>/set.json.
struct MeasuredSet {
    /// Set name from set.json, e.g. "cornstalk". Default: "".
    std::string name;
    /// Specimen facts. Default: all zero.
    SpecimenFacts specimen;
    /// Three-point bending curve, if the set has one. Default: none.
    std::optional<MeasuredCurve> bending;
    /// Sideward compression curve (branch 0 loading, 1 unloading), if any.
    /// Default: none.
    std::optional<MeasuredCurve> compression;
    /// Dynamic cutting work [J], if the set has it. Default: none.
    std::optional<MeasuredScalar> cutting_work;
    /// The "provenance" object of set.json, verbatim. Default: null.
    nlohmann::json provenance;
};

/// What load_curve_csv expects of a file.
struct CurveFormat {
    /// Test name copied into MeasuredCurve::test ("bending" | "compression").
    /// Default: "".
    std::string test;
    /// Columns that must be present. Each entry is matched against the column
    /// quantity names ("displacement", "force_sd", ...) or against a role
    /// ("x", "y", "y_sd", "branch"). x and y are always required.
    /// Default: empty (only x and y).
    std::vector<std::string> required_columns;
    /// Accept x as a dimensionless ratio (%, 1) as well as a length. Set for
    /// compression (deflection in % of the diameter). Default: false.
    bool allow_ratio_x = false;
    /// Require the loading points (branch 0, or all points without a branch
    /// column) to be strictly increasing in x. Default: true.
    bool require_monotonic_loading = true;
    /// Field separator; 0 = auto-detect from the header (the most frequent of
    /// ';', tab, ','). Default: 0.
    char separator = 0;

    /// Defaults for a test: "compression" sets allow_ratio_x; both set `test`.
    static CurveFormat for_test(const std::string& test);
};

/// Read one curve CSV. Header: one line naming quantity and unit per column
/// (`displacement [mm]`, `displacement (mm)` or `displacement_mm`), columns in
/// any order; separator ',', ';' or tab; decimal commas allowed with ';' or
/// tab; '#' comment lines and blank lines skipped. Column roles by quantity
/// name: displacement|deflection|position|x -> x; force|load|y -> y;
/// <name>_sd|sd_<name>|sd|std|<name>_std -> y_sd (same dimension as y);
/// branch (0 loading, 1 unloading, no unit; loading rows first) -> branch.
/// Other columns are checked for a known unit and otherwise ignored.
/// Quantity names may carry a prefix: `anvil_displacement`, `plate_force`.
/// Converts to SI. Throws InputError on any violation (rule "cannot open
/// file" if it cannot be read).
MeasuredCurve load_curve_csv(const std::filesystem::path& file, const CurveFormat& opts);

/// Read <dir>/set.json and the CSVs it names (relative to dir). Throws
/// InputError (file = <dir>/set.json, field = JSON pointer) for bad metadata
/// and whatever load_curve_csv throws for bad curves.
MeasuredSet load_measured_set(const std::filesystem::path& dir);

/// Check a curve's internal consistency (sizes, finiteness, sd >= 0, branch
/// values and order, strictly increasing loading x). Throws
/// std::invalid_argument describing the first problem.
void validate_curve(const MeasuredCurve& curve);

/// Write `curve` as CSV in canonical SI form: comma separator, header
/// `<x_quantity> [<x_unit>],<y_quantity> [N][,<y_quantity>_sd [N]][,branch]`,
/// shortest round-trip number formatting, preceded by "# <line>" for each
/// string of curve.metadata["comments"]. Reading the file back with
/// load_curve_csv reproduces x, y, y_sd, branch exactly. Atomic: writes
/// <path>.tmp then renames it over <path>. Throws std::invalid_argument for an
/// inconsistent curve, std::runtime_error on I/O failure.
void write_curve_csv(const std::filesystem::path& path, const MeasuredCurve& curve);

}  // namespace stalk
