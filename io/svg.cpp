#include "io/svg.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

namespace hn::io {
namespace {

std::string esc(const std::string& s) {
    std::string o;
    for (char c : s) {
        if (c == '<') o += "&lt;";
        else if (c == '>') o += "&gt;";
        else if (c == '&') o += "&amp;";
        else o += c;
    }
    return o;
}

std::string fmt(double v) {
    char b[32];
    if (std::abs(v) >= 1e6) std::snprintf(b, sizeof b, "%gM", v / 1e6);
    else if (std::abs(v) >= 1e4) std::snprintf(b, sizeof b, "%gk", v / 1e3);
    else std::snprintf(b, sizeof b, "%.4g", v);
    return b;
}

// A "nice" tick step for the range (1, 2 or 5 times a power of ten).
double tick_step(double range) {
    const double raw = range / 5.0, p = std::pow(10.0, std::floor(std::log10(raw)));
    for (double m : {1.0, 2.0, 5.0, 10.0})
        if (raw <= m * p) return m * p;
    return 10 * p;
}

}  // namespace

std::string LineChart::svg(int width, int height) const {
    const char* colors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"};
    double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
    for (const Series& s : series)
        for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
            if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
            x0 = std::min(x0, s.x[i]), x1 = std::max(x1, s.x[i]), y0 = std::min(y0, s.y[i]), y1 = std::max(y1, s.y[i]);
        }
    for (auto& [label, v] : hlines) y0 = std::min(y0, v), y1 = std::max(y1, v);
    if (!std::isfinite(x0)) x0 = 0, x1 = 1, y0 = 0, y1 = 1;
    if (x1 <= x0) x1 = x0 + 1;
    if (y1 <= y0) y1 = y0 + 1;
    y0 = std::min(y0, 0.0);
    size_t longest = 8;  // the legend's and reference lines' labels set the right margin
    for (const Series& s : series) longest = std::max(longest, s.name.size());
    for (auto& [label, v] : hlines) longest = std::max(longest, label.size() + 4);
    const double L = 70, R = 50 + 7.0 * double(longest), T = 40, Bm = 55;
    width = std::max(width, int(L + R + 300));
    const double W = width - L - R, H = height - T - Bm;
    auto X = [&](double x) { return L + (x - x0) / (x1 - x0) * W; };
    auto Y = [&](double y) { return T + H - (y - y0) / (y1 - y0) * H; };
    std::ostringstream o;
    o << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << width << "\" height=\"" << height
      << "\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
    o << "<text x=\"" << L + W / 2 << "\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">" << esc(title) << "</text>\n";
    const double xs = tick_step(x1 - x0), ys = tick_step(y1 - y0);
    for (double v = std::ceil(x0 / xs) * xs; v <= x1 + 1e-9; v += xs)
        o << "<line x1=\"" << X(v) << "\" y1=\"" << T << "\" x2=\"" << X(v) << "\" y2=\"" << T + H
          << "\" stroke=\"#eee\"/><text x=\"" << X(v) << "\" y=\"" << T + H + 16 << "\" text-anchor=\"middle\">" << fmt(v)
          << "</text>\n";
    for (double v = std::ceil(y0 / ys) * ys; v <= y1 + 1e-9; v += ys)
        o << "<line x1=\"" << L << "\" y1=\"" << Y(v) << "\" x2=\"" << L + W << "\" y2=\"" << Y(v)
          << "\" stroke=\"#eee\"/><text x=\"" << L - 6 << "\" y=\"" << Y(v) + 4 << "\" text-anchor=\"end\">" << fmt(v)
          << "</text>\n";
    o << "<rect x=\"" << L << "\" y=\"" << T << "\" width=\"" << W << "\" height=\"" << H
      << "\" fill=\"none\" stroke=\"#333\"/>\n";
    o << "<text x=\"" << L + W / 2 << "\" y=\"" << height - 12 << "\" text-anchor=\"middle\">" << esc(x_label) << "</text>\n";
    o << "<text transform=\"translate(18," << T + H / 2 << ") rotate(-90)\" text-anchor=\"middle\">" << esc(y_label)
      << "</text>\n";
    double last_label_y = -1e9;
    std::vector<std::pair<std::string, double>> lines = hlines;
    std::sort(lines.begin(), lines.end(), [](auto& a, auto& b) { return a.second > b.second; });
    for (auto& [label, v] : lines) {  // top to bottom, each label at least 13 px below the last
        const double ly = std::max(Y(v) + 4, last_label_y + 13);
        last_label_y = ly;
        o << "<line x1=\"" << L << "\" y1=\"" << Y(v) << "\" x2=\"" << L + W << "\" y2=\"" << Y(v)
          << "\" stroke=\"#888\" stroke-dasharray=\"5,4\"/><text x=\"" << L + W + 6 << "\" y=\"" << ly
          << "\" fill=\"#555\">" << esc(label) << " " << fmt(v) << "</text>\n";
    }
    for (size_t i = 0; i < series.size(); ++i) {
        const Series& s = series[i];
        const char* col = colors[i % 8];
        o << "<polyline fill=\"none\" stroke=\"" << col << "\" stroke-width=\"1.8\" points=\"";
        for (size_t j = 0; j < s.x.size() && j < s.y.size(); ++j)
            if (std::isfinite(s.x[j]) && std::isfinite(s.y[j])) o << X(s.x[j]) << "," << Y(s.y[j]) << " ";
        o << "\"/>\n";
        const double ly = T + 14 + 18 * double(i);
        o << "<line x1=\"" << L + W + 10 << "\" y1=\"" << ly << "\" x2=\"" << L + W + 30 << "\" y2=\"" << ly
          << "\" stroke=\"" << col << "\" stroke-width=\"3\"/><text x=\"" << L + W + 35 << "\" y=\"" << ly + 4 << "\">"
          << esc(s.name) << "</text>\n";
    }
    o << "</svg>\n";
    return o.str();
}

}  // namespace hn::io
