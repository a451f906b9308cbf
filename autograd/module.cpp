#include "autograd/module.h"

#include <cstdio>
#include <stdexcept>

namespace hn {
namespace {

bool under(const std::string& name, const std::string& prefix) {
    return prefix.empty() || name == prefix || (name.size() > prefix.size() && name.compare(0, prefix.size(), prefix) == 0 &&
                                                name[prefix.size()] == '.');
}

// The first `depth` dotted parts of a name (the whole name when it has fewer).
std::string module_of(const std::string& name, int depth) {
    size_t at = 0;
    for (int d = 0; d < depth; ++d) {
        at = name.find('.', at);
        if (at == std::string::npos) return name;
        if (d + 1 < depth) ++at;
    }
    return name.substr(0, at);
}

}  // namespace

template <class T>
StateDict<T> state_dict(const ParamStore<T>& params, const std::string& prefix) {
    StateDict<T> out;
    for (const Parameter<T>& p : params)
        if (under(p.name, prefix)) out[p.name] = p.value;
    return out;
}

template <class T>
LoadReport load_state_dict(ParamStore<T>& params, const StateDict<T>& dict, bool strict) {
    LoadReport report;
    for (const Parameter<T>& p : params) {
        const auto it = dict.find(p.name);
        if (it == dict.end()) {
            report.missing.push_back(p.name);
        } else if (it->second.rows() != p.value.rows() || it->second.cols() != p.value.cols()) {
            throw std::invalid_argument("load_state_dict: '" + p.name + "' is " + shape_str(it->second) +
                                        " in the dict but " + shape_str(p.value) + " in the model; nothing loaded");
        }
    }
    for (const auto& [name, value] : dict)
        if (!params.find(name)) report.unexpected.push_back(name);
    if (strict && (!report.missing.empty() || !report.unexpected.empty())) {
        std::string what = "load_state_dict:";
        if (!report.missing.empty())
            what += " " + std::to_string(report.missing.size()) + " parameter(s) without a value (the first: '" +
                    report.missing[0] + "')";
        if (!report.unexpected.empty())
            what += std::string(report.missing.empty() ? "" : ";") + " " + std::to_string(report.unexpected.size()) +
                    " name(s) without a parameter (the first: '" + report.unexpected[0] + "')";
        throw std::invalid_argument(what + "; nothing loaded (load_state_dict(..., false) loads what matches)");
    }
    for (Parameter<T>& p : params) {
        const auto it = dict.find(p.name);
        if (it != dict.end()) p.value = it->second;
    }
    return report;
}

template <class T>
std::string summary(const ParamStore<T>& params, int depth) {
    if (depth < 1) throw std::invalid_argument("summary: depth must be 1 or more, got " + std::to_string(depth));
    std::vector<std::string> order;
    std::map<std::string, std::pair<long, long>> count;  // module -> (tensors, scalars)
    long tensors = 0, scalars = 0;
    for (const Parameter<T>& p : params) {
        const std::string m = module_of(p.name, depth);
        if (!count.count(m)) order.push_back(m);
        auto& c = count[m];
        ++c.first;
        c.second += long(p.value.size());
        ++tensors;
        scalars += long(p.value.size());
    }
    size_t width = 6;  // "module"
    for (const std::string& m : order) width = std::max(width, m.size());
    std::string out;
    char line[512];
    std::snprintf(line, sizeof line, "%-*s %8s %12s\n", int(width), "module", "tensors", "parameters");
    out += line;
    for (const std::string& m : order) {
        std::snprintf(line, sizeof line, "%-*s %8ld %12ld\n", int(width), m.c_str(), count[m].first, count[m].second);
        out += line;
    }
    std::snprintf(line, sizeof line, "%-*s %8ld %12ld\n", int(width), "total", tensors, scalars);
    return out + line;
}

template <class T>
Dropout<T>::Dropout(double p, const Mode& mode, Rng& rng) : p_(p), mode_(&mode), rng_(&rng) {
    if (!(p >= 0.0 && p < 1.0)) throw std::invalid_argument("Dropout: p = " + std::to_string(p) + " is outside [0, 1)");
}

template StateDict<float> state_dict(const ParamStore<float>&, const std::string&);
template StateDict<double> state_dict(const ParamStore<double>&, const std::string&);
template LoadReport load_state_dict(ParamStore<float>&, const StateDict<float>&, bool);
template LoadReport load_state_dict(ParamStore<double>&, const StateDict<double>&, bool);
template std::string summary(const ParamStore<float>&, int);
template std::string summary(const ParamStore<double>&, int);
template class Dropout<float>;
template class Dropout<double>;

}  // namespace hn
