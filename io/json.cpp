#include "io/json.h"

#include <cmath>
#include <cstdio>

namespace hn::io {

std::string json_quote(const std::string& s) {
    std::string out = "\"";
    for (char ch : s) {
        switch (ch) {
            case '"': out += "\\\""; break;
            case '\\': out += "\\\\"; break;
            case '\n': out += "\\n"; break;
            case '\t': out += "\\t"; break;
            default:
                if (static_cast<unsigned char>(ch) < 0x20) {
                    char buf[8];
                    std::snprintf(buf, sizeof buf, "\\u%04x", ch);
                    out += buf;
                } else {
                    out += ch;
                }
        }
    }
    return out + "\"";
}

std::string json_number(double v) {
    if (!std::isfinite(v)) return "null";
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.9g", v);
    return buf;
}

JsonObject& JsonObject::add(const std::string& key, const std::string& value) { return add_raw(key, json_quote(value)); }
JsonObject& JsonObject::add(const std::string& key, double value) { return add_raw(key, json_number(value)); }
JsonObject& JsonObject::add(const std::string& key, bool value) { return add_raw(key, value ? "true" : "false"); }
JsonObject& JsonObject::add_raw(const std::string& key, const std::string& json) {
    items_.emplace_back(key, json);
    return *this;
}

namespace {
// Re-indents a nested multi-line JSON value by `pad`.
std::string nest(const std::string& json, const std::string& pad) {
    std::string out;
    for (char ch : json) {
        out += ch;
        if (ch == '\n') out += pad;
    }
    return out;
}
}  // namespace

std::string JsonObject::str(int indent) const {
    if (items_.empty()) return "{}";
    const std::string pad(static_cast<size_t>(indent), ' ');
    const std::string nl = indent > 0 ? "\n" : "";
    std::string out = "{" + nl;
    for (size_t i = 0; i < items_.size(); ++i) {
        out += pad + json_quote(items_[i].first) + ": " + (indent > 0 ? nest(items_[i].second, pad) : items_[i].second);
        out += (i + 1 < items_.size() ? "," : "") + nl;
    }
    return out + "}";
}

std::string json_array(const std::vector<std::string>& elements, int indent) {
    if (elements.empty()) return "[]";
    const std::string pad(static_cast<size_t>(indent), ' ');
    const std::string nl = indent > 0 ? "\n" : "";
    std::string out = "[" + nl;
    for (size_t i = 0; i < elements.size(); ++i) {
        out += pad + (indent > 0 ? nest(elements[i], pad) : elements[i]);
        out += (i + 1 < elements.size() ? "," : "") + nl;
    }
    return out + "]";
}

}  // namespace hn::io
