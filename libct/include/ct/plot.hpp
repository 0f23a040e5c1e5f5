// Line plots as PNG pictures, drawn with OpenCV (issue 6, "Series ... as CSV and PNG plots"): small multiples of
// x–y panels with axes, 1-2-5 ticks, labels and a legend — enough to look at a strain series without a plotting
// program. Text is OpenCV's Hershey font, so labels are ASCII ("theta", "<Z>_C").
//
// Conventions: a panel's data range is the union of its series' finite values, padded by 5 % (a flat series: ±0.5,
// or ±5 % of |value|); NaN or infinite points are skipped and break the line there; a series with one finite point is
// drawn as a marker. Pixel mapping of a panel: x → left + (x − x0)/(x1 − x0)·width, y upwards. Series colours cycle
// through a fixed palette (kPlotPalette) in series order. Deterministic (no fonts from the system).
#pragma once
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "ct/series.hpp"

namespace ct {

struct PlotSeries {
  std::string label;
  std::vector<double> x, y;  // the same length (ParameterError)
  bool markers = true;       // a marker at each point as well as the line
};
struct PlotPanel {
  std::string title, x_label, y_label;
  std::vector<PlotSeries> series;
};
inline const cv::Scalar kPlotPalette[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44},  {40, 39, 214},
                                          {189, 103, 148}, {75, 86, 140}, {194, 119, 227}, {127, 127, 127}};

// Tick positions covering [lo, hi] at a 1-2-5 step giving about `target` intervals (finite lo < hi and target ≥ 1,
// else ParameterError).
std::vector<double> nice_ticks(double lo, double hi, int target = 5);

// Where a panel's data went: the plot area in pixels and its data range (for tests and overlays).
struct PanelFrame {
  cv::Rect area;            // inside the axes
  double x0, x1, y0, y1;    // data range mapped onto area (y0 at the bottom)
  cv::Point2d to_pixel(double x, double y) const;
};
// Panels on a grid of `columns` columns (fewer when there are fewer panels), filled row by row, each panel_w ×
// panel_h pixels, white background (BGR, CV_8UC3); `frames` receives one PanelFrame per panel when given.
// ParameterError for no panel, columns < 1, panels smaller than 200 × 150 pixels, or a series whose x and y differ
// in length.
cv::Mat plot_panels(std::span<const PlotPanel> panels, int columns = 2, int panel_w = 520, int panel_h = 360,
                    std::vector<PanelFrame>* frames = nullptr);

// The series figures of `ct series`: series_plot = θ_total, ⟨Z⟩ / ⟨Z⟩_C / ⟨Z⟩_O, I2/I1 and I3/I1 of C, and the
// fraction of C that changed, each against strain (first cut); profiles_plot = ⟨θ_i⟩ against z − z0 (vertical, as
// the paper draws it), one curve per step.
// ParameterError unless there is one scan per step of `s`.
cv::Mat series_plot(std::span<const SeriesScan> scans, const Series& s);
cv::Mat profiles_plot(std::span<const SeriesScan> scans, const Series& s);

}  // namespace ct
