#include "calib/run_cache.h"

#include "core/atomic_file.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>

namespace stalk {

namespace {

std::string bits_of(double v) {
    std::uint64_t b;
    std::memcpy(&b, &v, sizeof b);
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(b));
    return buf;
}

double double_of(const std::string& s) {
    if (s.size() != 16 || s.find_first_not_of("0123456789abcdef") != std::string::npos)
        throw std::invalid_argument("not 16 hexadecimal digits: " + s);
    const std::uint64_t b = std::stoull(s, nullptr, 16);
    double v;
    std::memcpy(&v, &b, sizeof v);
    return v;
}

const char* test_name(int test) { return test == 0 ? "bending" : test == 1 ? "compression" : "cutting"; }

int test_of(const std::string& name) {
    if (name == "bending") return 0;
    if (name == "compression") return 1;
    if (name == "cutting") return 2;
    throw std::invalid_argument("unknown test " + name);
}

}  // namespace

std::string RunCache::key(int test, std::uint64_t seed, int sub, const std::vector<double>& theta,
                          const std::vector<std::pair<std::string, double>>& effects) {
    std::string k = std::string(test_name(test)) + ":" + std::to_string(seed) + ":" + std::to_string(sub) + "|";
    for (double t : theta) k += bits_of(t) + ",";
    k += "|";
    for (const auto& [name, g] : effects) k += name + "=" + bits_of(g) + ",";
    return k;
}

RunCache::RunCache(std::filesystem::path file, std::string inputs) : file_(std::move(file)), inputs_(std::move(inputs)) {
    std::error_code ec;
    if (!std::filesystem::exists(file_, ec)) return;
    read(file_, false);
    try {  // a last line cut by a crash (skipped by read) is ended, so that the next line appended is not glued to it
        end_last_line(file_, "simulation cache");
    } catch (const std::runtime_error& e) {
        throw RunCacheError(e.what());
    }
}

std::size_t RunCache::read(const std::filesystem::path& from, bool append) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(from, ec))
        throw RunCacheError("cannot read the simulation cache " + from.string() + ": not a regular file");
    std::ifstream in(from, std::ios::binary);
    if (!in) throw RunCacheError("cannot read the simulation cache " + from.string());
    std::size_t taken = 0, number = 0, good = 0, bad = 0, first_bad = 0;
    std::string line;
    while (std::getline(in, line)) {
        ++number;
        if (line.empty()) continue;
        std::string k;
        std::vector<double> values;
        nlohmann::json j;
        try {
            j = nlohmann::json::parse(line);
            if (!j.at("values").is_array() || !j.at("theta").is_array()) throw std::invalid_argument("not a simulation");
            if (j.at("inputs").get<std::string>() != inputs_) {
                std::lock_guard<std::mutex> lock(mutex_);
                ++stale_;  // made with another configuration, data, CoV, program or kernel: never used
                ++good;
                continue;
            }
            std::vector<double> theta;
            for (const auto& t : j.at("theta")) theta.push_back(double_of(t.get<std::string>()));
            std::vector<std::pair<std::string, double>> effects;
            for (const auto& e : j.at("effects")) effects.emplace_back(e.at(0).get<std::string>(), double_of(e.at(1).get<std::string>()));
            k = key(test_of(j.at("test").get<std::string>()), j.at("seed").get<std::uint64_t>(), j.at("sub").get<int>(), theta, effects);
            values = j.at("values").get<std::vector<double>>();
        } catch (const std::exception&) {
            if (bad++ == 0) first_bad = number;  // a line a crash cut (ended by the next run): skipped
            continue;
        }
        ++good;
        std::lock_guard<std::mutex> lock(mutex_);
        if (append && cache_.count(k)) continue;
        if (append) write_line(j.dump());
        cache_[k] = std::move(values);
        ++taken;
    }
    if (bad > 0 && good == 0)  // not one simulation: another kind of file
        throw RunCacheError(from.string() + " line " + std::to_string(first_bad) +
                            ": not a simulation of a diagnosis (a JSON object with inputs, test, seed, sub, theta, "
                            "effects, values), and no line of it is; is it a diagnosis_runs.jsonl?");
    std::lock_guard<std::mutex> lock(mutex_);
    skipped_ += bad;
    return taken;
}

std::size_t RunCache::import(const std::filesystem::path& other) {
    std::error_code ec;
    if (!std::filesystem::exists(other, ec)) throw RunCacheError("cannot read the simulation cache " + other.string() + ": no such file");
    return read(other, true);
}

std::optional<std::vector<double>> RunCache::lookup(const std::string& k, std::size_t size) const {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = cache_.find(k);
    if (it == cache_.end() || it->second.size() != size) return std::nullopt;
    ++hits_;
    return it->second;
}

void RunCache::put(int test, std::uint64_t seed, int sub, const std::vector<double>& theta,
                   const std::vector<std::pair<std::string, double>>& effects, const std::vector<double>& values) {
    {
        std::lock_guard<std::mutex> lock(mutex_);
        ++runs_;
    }
    for (double v : values)
        if (!std::isfinite(v)) return;
    nlohmann::json th = nlohmann::json::array(), ef = nlohmann::json::array();
    for (double t : theta) th.push_back(bits_of(t));
    for (const auto& [name, g] : effects) ef.push_back({name, bits_of(g)});
    const nlohmann::json j = {{"inputs", inputs_}, {"test", test_name(test)}, {"seed", seed}, {"sub", sub},
                              {"theta", th}, {"effects", ef}, {"values", values}};
    const std::string k = key(test, seed, sub, theta, effects);
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = cache_.find(k);
    if (it != cache_.end() && it->second.size() == values.size()) return;  // (one of another length is replaced)
    write_line(j.dump());
    ++written_;
    cache_[k] = values;
}

void RunCache::write_line(const std::string& text) {
    try {
        append_line_synced(file_, text, "simulation cache");
    } catch (const std::runtime_error& e) {
        throw RunCacheError(e.what());  // not a runtime_error: the diagnosis would take it for a failed simulation
    }
}

std::size_t RunCache::locked(const std::size_t& count) const {
    std::lock_guard<std::mutex> lock(mutex_);
    return count;
}

std::size_t RunCache::cached() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return cache_.size();
}

}  // namespace stalk
