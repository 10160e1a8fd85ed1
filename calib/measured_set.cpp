// Loading of a measured set: <dir>/set.json plus the curve CSVs it names.
//
// set.json (format "stalk-measured-set/1"; see measurements/cornstalk/README.md):
// {
//   "format": "stalk-measured-set/1",              optional, checked if present
//   "name": "cornstalk",                           required, non-empty string
//   "specimen": {                                  required
//     "diameter": {"value": 18.2,  "unit": "mm"},  length, > 0
//     "length":   {"value": 123.9, "unit": "mm"},  length, > 0
//     "mass":     {"value": 32.9,  "unit": "g"},   mass, > 0
//     "moisture": {"value": 51.68, "unit": "%"},   ratio, >= 0
//     "n_specimens": 10                            integer >= 1
//   },
//   "tests": {                                     required, >= 1 entry
//     "bending":     {"file": "bending.csv", "columns": ["displacement", "force"]},
//     "compression": {"file": "compression.csv", "columns": [...],
//                     "sd_correlation_length": {"value": 10, "unit": "%"}},   optional, >= 0, the
//                     abscissa's dimension (length for bending, ratio or length for compression):
//                     MeasuredCurve::sd_correlation_length
//     or, instead of "file", one file per specimen (calib/measured_specimens.h):
//     "bending": {"specimens": ["specimens/b01.csv", "specimens/b02.csv", ...],   >= 2 files
//                 "grid_step": {"value": 0.1, "unit": "mm"},   optional, > 0 (default: overlap / 200)
//                 "sd_window": 2},                            optional, integer >= 0 (default 2)
//                 the mean, sd, count and estimated correlation length come from the files; a stated
//                 sd_correlation_length replaces the estimate
//     "cutting": {"quantity": "cutting_work", "mean": 21.92, "sd": 6.8,
//                 "unit": "J", "n_specimens": 10}
//   },
//   "provenance": {...}                            required (object or string)
// }
// Curve entries may carry further keys; the whole entry is copied into
// MeasuredCurve::metadata["set_entry"].
#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "calib/measured_data.h"
#include "calib/measured_specimens.h"
#include "calib/units.h"

namespace stalk {

namespace {

using nlohmann::json;

struct Ctx {
    std::string file;  // path of set.json as a string

    [[noreturn]] void fail(const std::string& ptr, const std::string& rule, int line = 0) const {
        throw InputError(file, line, ptr, rule);
    }

    const json& member(const json& obj, const std::string& ptr, const std::string& key) const {
        if (!obj.is_object()) fail(ptr, "must be an object");
        const auto it = obj.find(key);
        if (it == obj.end() || it->is_null()) fail(ptr + "/" + key, "missing");
        return *it;
    }

    const json& object(const json& obj, const std::string& ptr, const std::string& key) const {
        const json& v = member(obj, ptr, key);
        if (!v.is_object()) fail(ptr + "/" + key, "must be an object");
        return v;
    }

    std::string string(const json& obj, const std::string& ptr, const std::string& key) const {
        const json& v = member(obj, ptr, key);
        if (!v.is_string() || v.get_ref<const std::string&>().empty())
            fail(ptr + "/" + key, "must be a non-empty string");
        return v.get<std::string>();
    }

    double number(const json& obj, const std::string& ptr, const std::string& key) const {
        const json& v = member(obj, ptr, key);
        if (!v.is_number()) fail(ptr + "/" + key, "value " + v.dump() + " is not a number");
        const double d = v.get<double>();
        if (!std::isfinite(d)) fail(ptr + "/" + key, "value is not finite");
        return d;
    }

    int positive_int(const json& obj, const std::string& ptr, const std::string& key) const {
        const json& v = member(obj, ptr, key);
        if (!v.is_number_integer() || v.get<long long>() < 1 || v.get<long long>() > 1000000)
            fail(ptr + "/" + key, "value " + v.dump() + " must be a positive integer");
        return v.get<int>();
    }

    Unit unit(const json& obj, const std::string& ptr, Dimension dim) const {
        const std::string sym = string(obj, ptr, "unit");
        const auto u = find_unit(sym);
        if (!u) fail(ptr + "/unit", "unknown unit '" + sym + "'");
        if (u->dimension != dim)
            fail(ptr + "/unit", "unit '" + sym + "' is not a " + std::string(dimension_name(dim)) + " unit");
        return *u;
    }

    /// {"value": v, "unit": u} -> v in SI.
    double quantity(const json& obj, const std::string& ptr, const std::string& key, Dimension dim,
                    bool strictly_positive) const {
        const std::string p = ptr + "/" + key;
        const json& q = member(obj, ptr, key);
        if (!q.is_object()) fail(p, "must be an object {\"value\": ..., \"unit\": ...}");
        const double v = to_si(number(q, p, "value"), unit(q, p, dim));
        if (strictly_positive ? !(v > 0.0) : !(v >= 0.0))
            fail(p + "/value", strictly_positive ? "must be > 0" : "must be >= 0");
        return v;
    }
};

int line_of_byte(const std::string& text, std::size_t byte) {
    byte = std::min(byte, text.size());
    return 1 + static_cast<int>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(byte), '\n'));
}

CurveFormat entry_format(const Ctx& cx, const json& entry, const std::string& ptr, const std::string& test) {
    CurveFormat fmt = CurveFormat::for_test(test);
    if (const auto it = entry.find("columns"); it != entry.end()) {
        if (!it->is_array()) cx.fail(ptr + "/columns", "must be an array of column names");
        for (std::size_t i = 0; i < it->size(); ++i) {
            if (!(*it)[i].is_string())
                cx.fail(ptr + "/columns/" + std::to_string(i), "must be a string");
            fmt.required_columns.push_back((*it)[i].get<std::string>());
        }
    }
    return fmt;
}

std::filesystem::path entry_file(const Ctx& cx, const std::filesystem::path& dir, const json& v, const std::string& ptr) {
    if (!v.is_string() || v.get_ref<const std::string&>().empty()) cx.fail(ptr, "must be a non-empty string");
    const std::string rel = v.get<std::string>();
    const std::filesystem::path relp(rel);
    if (relp.is_absolute()) cx.fail(ptr, "must be a path relative to the set directory");
    const std::filesystem::path csv = dir / relp;
    if (!std::filesystem::is_regular_file(csv)) cx.fail(ptr, "file '" + rel + "' not found");
    return csv;
}

// a curve given as single-specimen files: their mean, spread and correlation length on a common grid
MeasuredCurve load_specimen_curves(const Ctx& cx, const std::filesystem::path& dir, const json& entry, const std::string& ptr,
                                   const std::string& test, const CurveFormat& fmt) {
    const json& list = entry.at("specimens");
    if (!list.is_array() || list.size() < 2)
        cx.fail(ptr + "/specimens", "must be an array of at least 2 specimen files (the spread needs them)");
    std::vector<MeasuredCurve> curves;
    for (std::size_t k = 0; k < list.size(); ++k) {
        curves.push_back(load_curve_csv(entry_file(cx, dir, list[k], ptr + "/specimens/" + std::to_string(k)), fmt));
        curves.back().test = test;
    }
    double step = 0;
    if (entry.contains("grid_step")) {
        const Dimension dim = curves.front().x_unit == "m" ? Dimension::length : Dimension::ratio;
        step = cx.quantity(entry, ptr, "grid_step", dim, true);
    }
    int window = kDefaultSdWindow;
    if (const auto it = entry.find("sd_window"); it != entry.end()) {
        if (!it->is_number_integer() || it->get<long long>() < 0 || it->get<long long>() > 100000)
            cx.fail(ptr + "/sd_window", "value " + it->dump() + " must be an integer >= 0 (grid points either side)");
        window = it->get<int>();
    }
    try {
        return mean_of_specimens(curves, step, window);
    } catch (const SpecimenError& e) {
        cx.fail(e.index < 0 ? ptr + "/specimens" : ptr + "/specimens/" + std::to_string(e.index), e.rule);
    }
}

MeasuredCurve load_curve_entry(const Ctx& cx, const std::filesystem::path& dir, const json& entry,
                               const std::string& test) {
    const std::string ptr = "/tests/" + test;
    if (!entry.is_object()) cx.fail(ptr, "must be an object");
    const CurveFormat fmt = entry_format(cx, entry, ptr, test);
    const bool by_specimen = entry.contains("specimens");
    if (by_specimen && entry.contains("file"))
        cx.fail(ptr, "give either \"file\" (the mean curve) or \"specimens\" (one file per specimen), not both");
    for (const char* key : {"grid_step", "sd_window"})
        if (!by_specimen && entry.contains(key)) cx.fail(ptr + "/" + key, "only for a curve given as \"specimens\"");
    MeasuredCurve c = by_specimen ? load_specimen_curves(cx, dir, entry, ptr, test, fmt)
                                  : load_curve_csv(entry_file(cx, dir, cx.member(entry, ptr, "file"), ptr + "/file"), fmt);
    if (const auto it = entry.find("sd_correlation_length"); it != entry.end()) {
        // in the abscissa's own unit: a length for a curve over metres, a ratio for one over fractions of D;
        // stated beside specimen curves it replaces their estimate (which stays in the metadata)
        const Dimension dim = c.x_unit == "m" ? Dimension::length : Dimension::ratio;
        if (c.y_sd.empty())
            cx.fail(ptr + "/sd_correlation_length", "the curve has no sd column whose correlation it could describe");
        c.sd_correlation_length = cx.quantity(entry, ptr, "sd_correlation_length", dim, false);
    }
    c.metadata["set_entry"] = entry;
    return c;
}

MeasuredScalar load_scalar_entry(const Ctx& cx, const json& entry, const std::string& test) {
    const std::string ptr = "/tests/" + test;
    if (!entry.is_object()) cx.fail(ptr, "must be an object");
    MeasuredScalar s;
    s.test = test;
    s.quantity = entry.contains("quantity") ? cx.string(entry, ptr, "quantity") : "cutting_work";
    if (s.quantity != "cutting_work")
        cx.fail(ptr + "/quantity", "unknown quantity '" + s.quantity + "' (expected cutting_work)");
    const Unit u = cx.unit(entry, ptr, Dimension::energy);
    s.unit = std::string(si_symbol(Dimension::energy));
    s.mean = to_si(cx.number(entry, ptr, "mean"), u);
    s.sd = to_si(cx.number(entry, ptr, "sd"), u);
    if (!(s.mean > 0.0)) cx.fail(ptr + "/mean", "must be > 0");
    if (!(s.sd >= 0.0)) cx.fail(ptr + "/sd", "is negative (sd must be >= 0)");
    s.n_specimens = cx.positive_int(entry, ptr, "n_specimens");
    return s;
}

}  // namespace

MeasuredSet load_measured_set(const std::filesystem::path& dir) {
    const std::filesystem::path set_path = dir / "set.json";
    Ctx cx{set_path.string()};
    std::ifstream in(set_path, std::ios::binary);
    if (!in) cx.fail("", "cannot open file");
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    if (text.find_first_not_of(" \t\r\n") == std::string::npos) cx.fail("", "empty file");

    json j;
    try {
        j = json::parse(text);
    } catch (const json::parse_error& e) {
        cx.fail("", std::string("invalid JSON: ") + e.what(), line_of_byte(text, e.byte > 0 ? e.byte - 1 : 0));
    }
    if (!j.is_object()) cx.fail("", "top level must be a JSON object");
    if (const auto it = j.find("format"); it != j.end() && *it != "stalk-measured-set/1")
        cx.fail("/format", "unsupported format " + it->dump() + " (expected \"stalk-measured-set/1\")");

    MeasuredSet set;
    set.name = cx.string(j, "", "name");

    const json& sp = cx.object(j, "", "specimen");
    set.specimen.diameter_m = cx.quantity(sp, "/specimen", "diameter", Dimension::length, true);
    set.specimen.length_m = cx.quantity(sp, "/specimen", "length", Dimension::length, true);
    set.specimen.mass_kg = cx.quantity(sp, "/specimen", "mass", Dimension::mass, true);
    set.specimen.moisture_fraction = cx.quantity(sp, "/specimen", "moisture", Dimension::ratio, false);
    set.specimen.n_specimens = cx.positive_int(sp, "/specimen", "n_specimens");

    const json& tests = cx.object(j, "", "tests");
    if (tests.empty()) cx.fail("/tests", "no tests listed");
    for (const auto& [name, entry] : tests.items()) {
        if (name == "bending") set.bending = load_curve_entry(cx, dir, entry, name);
        else if (name == "compression") set.compression = load_curve_entry(cx, dir, entry, name);
        else if (name == "cutting") set.cutting_work = load_scalar_entry(cx, entry, name);
        else cx.fail("/tests/" + name, "unknown test (expected bending, compression or cutting)");
    }

    const json& prov = cx.member(j, "", "provenance");
    if (!prov.is_object() && !prov.is_string()) cx.fail("/provenance", "must be an object or a string");
    set.provenance = prov;
    return set;
}

}  // namespace stalk
