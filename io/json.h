// io/json.h — a minimal JSON writer (objects, arrays, strings, numbers).
//
//   hn::io::JsonObject o;
//   o.add("env", "pcp").add("avg_steps", 9.81).add_raw("config", other.str());
//   write_file_atomic("eval.json", o.str());
//
// Numbers are written with 9 significant digits (exact for float); NaN and
// infinities, which JSON cannot hold, are written as null. Keys keep their
// insertion order.
#pragma once

#include <string>
#include <utility>
#include <vector>

namespace hn::io {

std::string json_quote(const std::string& s);
std::string json_number(double v);

class JsonObject {
public:
    JsonObject& add(const std::string& key, const std::string& value);
    JsonObject& add(const std::string& key, const char* value) { return add(key, std::string(value)); }
    JsonObject& add(const std::string& key, double value);
    JsonObject& add(const std::string& key, int value) { return add(key, static_cast<double>(value)); }
    JsonObject& add(const std::string& key, bool value);
    // value is already JSON (an object, an array, ...)
    JsonObject& add_raw(const std::string& key, const std::string& json);
    std::string str(int indent = 2) const;
    bool empty() const { return items_.empty(); }

private:
    std::vector<std::pair<std::string, std::string>> items_;  // key, JSON value
};

// "[a, b, c]" from already-JSON elements, one per line when indent > 0.
std::string json_array(const std::vector<std::string>& elements, int indent = 2);

}  // namespace hn::io
