// io/svg.h — a line chart as a standalone SVG file (no dependencies).
//
//   hn::io::LineChart ch{"PCP: average steps", "env-steps", "avg steps"};
//   ch.series.push_back({"hetnet", xs, ys});
//   write_file_atomic("curve.svg", ch.svg());
#pragma once

#include <string>
#include <vector>

namespace hn::io {

struct Series {
    std::string name;
    std::vector<double> x, y;
};

struct LineChart {
    std::string title, x_label, y_label;
    std::vector<Series> series;
    std::vector<std::pair<std::string, double>> hlines;  // labelled horizontal reference lines
    std::string svg(int width = 720, int height = 420) const;
};

}  // namespace hn::io
