// The merge's outputs: campaign.json, CSV tables and an HTML report with
// the NEES bands, ATE distributions and times (plots by report/svg_plot.h).
#include <algorithm>
#include <cstdio>
#include <sstream>

#include "fullslam/campaign/campaign.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/report/svg_plot.h"

namespace fullslam {
namespace {

constexpr const char* kColors[] = {
    "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf"};

// One estimator's pose NEES series and scores, as the cell reports them.
struct EstimatorView {
  std::string name;
  const MonteCarloSummary* pose = nullptr;
  const ConsistencyCampaign::EstimatorScores* scores = nullptr;  // With --estimators only.
};

std::vector<EstimatorView> Views(const ConsistencyCampaign& c) {
  std::vector<EstimatorView> views;
  if (c.estimators.empty()) {
    views.push_back({"ekf", &c.ekf_pose, nullptr});
    views.push_back({"graph", &c.graph_pose, nullptr});
  }
  for (const auto& e : c.estimators) views.push_back({e.name, &e.pose, &e});
  return views;
}

void WriteCellsCsv(const std::vector<CampaignCell>& cells,
                   const CampaignMerge& merge,
                   std::ostream& csv) {
  csv << "cell,world,steps,noise,estimator,runs,pose_nees,fraction_inside,pose_lower,pose_upper,"
         "landmark_nees,joint_nees_per_dof,joint_lower,joint_upper,ate_rmse,map_rmse\n";
  for (std::size_t c = 0; c < cells.size(); ++c) {
    if (!merge.cells[c]) continue;
    const ConsistencyCampaign& r = *merge.cells[c];
    for (const EstimatorView& v : Views(r)) {
      csv << cells[c].name << ',' << ToString(cells[c].world) << ',' << cells[c].steps << ','
          << FormatDouble(cells[c].noise) << ',' << v.name << ',' << r.succeeded_runs << ','
          << FormatDouble(v.pose->overall_average) << ',' << FormatDouble(v.pose->fraction_inside)
          << ',' << FormatDouble(v.pose->lower) << ',' << FormatDouble(v.pose->upper) << ',';
      if (v.scores) {
        const auto& s = *v.scores;
        csv << FormatDouble(s.landmark_nees) << ',' << FormatDouble(s.joint_nees_per_dof) << ','
            << FormatDouble(s.joint_lower) << ',' << FormatDouble(s.joint_upper) << ','
            << FormatDouble(s.ate_rmse) << ',' << FormatDouble(s.map_rmse) << '\n';
      } else {
        const double landmark = v.name == "ekf" ? r.ekf_landmark_nees : r.graph_landmark_nees;
        csv << FormatDouble(landmark) << ",,,,,\n";
      }
    }
  }
}

void WriteNeesCsv(const std::vector<CampaignCell>& cells,
                  const CampaignMerge& merge,
                  std::ostream& csv) {
  csv << "cell,estimator,time_s,average_nees,runs,lower,upper\n";
  for (std::size_t c = 0; c < cells.size(); ++c) {
    if (!merge.cells[c]) continue;
    const ConsistencyCampaign& r = *merge.cells[c];
    for (const EstimatorView& v : Views(r)) {
      for (std::size_t k = 0; k < v.pose->average.size(); ++k) {
        csv << cells[c].name << ',' << v.name << ','
            << FormatDouble(k < r.step_times_s.size() ? r.step_times_s[k] : 0.0) << ','
            << FormatDouble(v.pose->average[k]) << ',' << v.pose->runs[k] << ','
            << FormatDouble(v.pose->lower) << ',' << FormatDouble(v.pose->upper) << '\n';
      }
    }
  }
}

// A CSV field (RFC 4180): quoted, with its quotes doubled, when it holds a
// comma, a quote or a line break.
std::string Csv(const std::string& field) {
  if (field.find_first_of(",\"\r\n") == std::string::npos) return field;
  std::string out = "\"";
  for (char c : field) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

void WriteShardsCsv(const CampaignMerge& merge, std::ostream& csv) {
  csv << "index,id,seed,status,time_s,host,error\n";
  std::vector<std::pair<int, std::string>> lines;
  for (const ShardRecord& r : merge.records) {
    std::ostringstream line;
    line << r.shard.index << ',' << r.shard.id << ',' << r.shard.seed << ','
         << (r.outcome.result || r.sweep ? "ok" : "run_failed") << ',' << FormatDouble(r.time_s)
         << ',' << Csv(r.host) << ',' << Csv(r.outcome.result || r.sweep ? "" : r.outcome.failure)
         << "\n";
    lines.emplace_back(r.shard.index, line.str());
  }
  for (const auto& m : merge.missing) {
    std::ostringstream line;
    line << m.shard.index << ',' << m.shard.id << ',' << m.shard.seed << ",missing,,,"
         << Csv(m.failures.empty() ? "" : m.failures.back()) << "\n";
    lines.emplace_back(m.shard.index, line.str());
  }
  std::sort(lines.begin(), lines.end());
  for (const auto& l : lines) csv << l.second;
}

std::string NeesPlot(const CampaignCell& cell, const ConsistencyCampaign& r) {
  SvgPlot::Options o;
  o.title = cell.name + ": average pose NEES over " + std::to_string(r.succeeded_runs) + " runs";
  o.x_label = "time [s]";
  o.y_label = "average NEES (3 dof)";
  o.width = 760;
  o.height = 420;
  o.legend_outside = true;
  o.legend_width = 180;
  const std::vector<EstimatorView> views = Views(r);
  o.y_max = 6.0 * std::max(views.front().pose->upper, 1.0);
  SvgPlot plot(o);
  plot.AddBand("95% bounds", views.front().pose->lower, views.front().pose->upper, "#2ca02c");
  for (std::size_t e = 0; e < views.size(); ++e) {
    std::vector<Eigen::Vector2d> points;
    for (std::size_t k = 0; k < views[e].pose->average.size() && k < r.step_times_s.size(); ++k) {
      points.emplace_back(r.step_times_s[k], views[e].pose->average[k]);
    }
    plot.AddLine(views[e].name, points, kColors[e % 8]);
  }
  return plot.ToSvg();
}

// Per-run ATE of each estimator of the cell, one column of points each.
std::string AtePlot(const CampaignSpec& spec, const CampaignMerge& merge, int cell) {
  SvgPlot::Options o;
  o.title = "ATE per run (estimators left to right: the order of the spec)";
  o.x_label = "estimator";
  o.y_label = "position RMSE [m]";
  o.width = 760;
  o.height = 360;
  o.legend_outside = true;
  o.legend_width = 180;
  SvgPlot plot(o);
  std::vector<std::vector<Eigen::Vector2d>> columns(spec.estimators.size());
  for (const ShardRecord& r : merge.records) {
    if (r.shard.cell != cell || !r.outcome.result) continue;
    const ConsistencyRun& run = *r.outcome.result;
    std::size_t filter = 0;
    for (std::size_t e = 0; e < spec.estimators.size(); ++e) {
      const double ate = spec.estimators[e] == "graph"
                             ? run.graph_scores.ate
                             : (filter < run.filters.size() ? run.filters[filter++].ate : 0.0);
      const double jitter = 0.3 * ((r.shard.run % 7) / 6.0 - 0.5);
      columns[e].emplace_back(static_cast<double>(e) + jitter, ate);
    }
  }
  for (std::size_t e = 0; e < columns.size(); ++e) {
    plot.AddPoints(spec.estimators[e], columns[e], kColors[e % 8], 3.0);
  }
  return plot.ToSvg();
}

std::string TimeTable(const CampaignMerge& merge) {
  double total = 0.0, longest = 0.0;
  for (const ShardRecord& r : merge.records) {
    total += r.time_s;
    longest = std::max(longest, r.time_s);
  }
  std::ostringstream html;
  html << "<p>Shards done: " << merge.records.size() << "; missing: " << merge.missing.size()
       << ". Run time summed over shards " << FormatDouble(total) << " s, longest shard "
       << FormatDouble(longest) << " s (wall times: they differ from run to run; campaign.json "
       << "holds none).</p>\n";
  if (!merge.missing.empty()) {
    html << "<table><tr><th>missing shard</th><th>seed</th><th>attempts</th><th>last "
            "error</th></tr>\n";
    for (const auto& m : merge.missing) {
      html << "<tr><td>" << XmlEscape(m.shard.id) << "</td><td>" << m.shard.seed << "</td><td>"
           << m.failures.size() << "</td><td>"
           << XmlEscape(m.failures.empty() ? "never ran" : m.failures.back()) << "</td></tr>\n";
    }
    html << "</table>\n";
  }
  return html.str();
}

std::string CellSection(const CampaignSpec& spec,
                        const CampaignMerge& merge,
                        const std::vector<CampaignCell>& cells,
                        std::size_t c) {
  std::ostringstream html;
  html << "<h2>" << XmlEscape(cells[c].name) << "</h2>\n";
  if (!merge.cells[c]) {
    html << "<p>No result: no shard of this cell is done, or every run failed.</p>\n";
    return html.str();
  }
  const ConsistencyCampaign& r = *merge.cells[c];
  html << NeesPlot(cells[c], r) << "\n";
  html << "<table><tr><th>estimator</th><th>pose NEES</th><th>inside bounds</th>"
          "<th>landmark NEES</th><th>joint NEES / dof [bounds]</th><th>ATE [m]</th>"
          "<th>map [m]</th><th>time per run [s]</th></tr>\n";
  for (const EstimatorView& v : Views(r)) {
    html << "<tr><td>" << v.name << "</td><td>" << FormatDouble(v.pose->overall_average)
         << "</td><td>" << FormatDouble(100 * v.pose->fraction_inside) << "%</td>";
    if (v.scores) {
      const auto& s = *v.scores;
      html << "<td>" << FormatDouble(s.landmark_nees) << "</td><td>"
           << FormatDouble(s.joint_nees_per_dof) << " [" << FormatDouble(s.joint_lower) << ", "
           << FormatDouble(s.joint_upper) << "]</td><td>" << FormatDouble(s.ate_rmse) << "</td><td>"
           << FormatDouble(s.map_rmse) << "</td><td>" << FormatDouble(s.time_s) << "</td>";
    } else {
      html << "<td>" << FormatDouble(v.name == "ekf" ? r.ekf_landmark_nees : r.graph_landmark_nees)
           << "</td><td></td><td></td><td></td><td></td>";
    }
    html << "</tr>\n";
  }
  html << "</table>\n";
  if (!r.estimators.empty()) html << AtePlot(spec, merge, static_cast<int>(c)) << "\n";
  if (!r.failed_runs.empty()) {
    html << "<p>" << r.failed_runs.size() << " runs failed and are left out (campaign.json "
         << "names them).</p>\n";
  }
  return html.str();
}

std::string SweepHtml(const CampaignSpec& spec, const CampaignMerge& merge);

std::string ReportHtml(const CampaignSpec& spec, const CampaignMerge& merge) {
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  std::ostringstream html;
  const bool sweep = spec.kind == CampaignKind::kSweep;
  html << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>fullslam campaign</title>\n"
          "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
          "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:3px 8px}</style>"
          "</head><body>\n<h1>"
       << (sweep ? "Benchmark sweep" : "Consistency campaign") << "</h1>\n<pre>"
       << XmlEscape(spec.ToJson()) << "</pre>\n"
       << TimeTable(merge);
  if (sweep) html << SweepHtml(spec, merge);
  for (std::size_t c = 0; c < cells.size() && !sweep; ++c)
    html << CellSection(spec, merge, cells, c);
  html << "</body></html>\n";
  return html.str();
}

// The record of each cell of a sweep (one shard per cell), or none.
std::vector<const ShardRecord*> SweepRecords(const CampaignSpec& spec, const CampaignMerge& merge) {
  std::vector<const ShardRecord*> by_cell(CampaignCells(spec).size(), nullptr);
  for (const ShardRecord& r : merge.records) by_cell[static_cast<std::size_t>(r.shard.cell)] = &r;
  return by_cell;
}

void WriteResultsCsv(const CampaignSpec& spec, const CampaignMerge& merge, std::ostream& csv) {
  csv << "cell,dataset,optimizer,status,poses,landmarks,factors,init,initial_chi2,final_chi2,"
         "iterations,termination,outliers,error\n";
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  const std::vector<const ShardRecord*> records = SweepRecords(spec, merge);
  for (std::size_t c = 0; c < cells.size(); ++c) {
    csv << cells[c].name << ',' << Csv(spec.datasets[static_cast<std::size_t>(cells[c].dataset)])
        << ',' << spec.optimizers[static_cast<std::size_t>(cells[c].optimizer)].name << ',';
    const ShardRecord* r = records[c];
    if (r == nullptr) {
      csv << "missing,,,,,,,,,,\n";
    } else if (!r->sweep) {
      csv << "failed,,,,,,,,,," << Csv(r->outcome.failure) << "\n";
    } else {
      const SweepResult& x = *r->sweep;
      csv << "ok," << x.poses << ',' << x.landmarks << ',' << x.factors << ',' << x.init << ','
          << FormatDouble(x.initial_chi2) << ',' << FormatDouble(x.final_chi2) << ','
          << x.iterations << ',' << x.termination << ',' << x.outliers << ",\n";
    }
  }
}

// A table per dataset: a row per configuration.
std::string SweepHtml(const CampaignSpec& spec, const CampaignMerge& merge) {
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  const std::vector<const ShardRecord*> records = SweepRecords(spec, merge);
  std::ostringstream html;
  for (std::size_t d = 0; d < spec.datasets.size(); ++d) {
    html
        << "<h2>" << XmlEscape(spec.datasets[d]) << "</h2>\n<table><tr><th>optimizer</th>"
        << "<th>guess</th><th>initial &chi;&sup2;</th><th>final &chi;&sup2;</th><th>iterations</th>"
        << "<th>termination</th><th>outliers</th><th>time [s]</th></tr>\n";
    for (std::size_t c = 0; c < cells.size(); ++c) {
      if (cells[c].dataset != static_cast<int>(d)) continue;
      const ShardRecord* r = records[c];
      html << "<tr><td>"
           << XmlEscape(spec.optimizers[static_cast<std::size_t>(cells[c].optimizer)].name)
           << "</td>";
      if (r == nullptr || !r->sweep) {
        html << "<td colspan=\"7\">"
             << XmlEscape(r == nullptr ? "missing" : "failed: " + r->outcome.failure) << "</td>";
      } else {
        const SweepResult& x = *r->sweep;
        html << "<td>" << x.init << "</td><td>" << FormatDouble(x.initial_chi2) << "</td><td>"
             << FormatDouble(x.final_chi2) << "</td><td>" << x.iterations << "</td><td>"
             << x.termination << "</td><td>" << x.outliers << "</td><td>" << FormatDouble(r->time_s)
             << "</td>";
      }
      html << "</tr>\n";
    }
    html << "</table>\n";
  }
  return html.str();
}

}  // namespace

Status WriteCampaignOutputs(const CampaignSpec& spec,
                            const CampaignMerge& merge,
                            const std::string& dir) {
  const std::vector<CampaignCell> cells = CampaignCells(spec);
  if (merge.cells.size() != cells.size()) {
    return Status::InvalidArgument("the merge is not of this spec");
  }
  const bool sweep = spec.kind == CampaignKind::kSweep;
  const std::vector<std::string> names =
      sweep ? std::vector<std::string>{"campaign.json", "shards.csv", "report.html", "results.csv"}
            : std::vector<std::string>{
                  "campaign.json", "shards.csv", "report.html", "cells.csv", "nees.csv"};
  std::vector<std::string> paths;
  paths.reserve(names.size() + 2 * cells.size());
  for (const std::string& name : names) paths.push_back(dir + "/" + name);
  // Each cell's figures as SVG files beside the report (for papers).
  for (std::size_t c = 0; c < cells.size() && !sweep; ++c) {
    if (!merge.cells[c]) continue;
    paths.push_back(dir + "/" + cells[c].name + "_nees.svg");
    if (!merge.cells[c]->estimators.empty())
      paths.push_back(dir + "/" + cells[c].name + "_ate.svg");
  }
  std::vector<AtomicFile> files(paths.size());
  for (std::size_t k = 0; k < paths.size(); ++k) {
    if (Status s = files[k].Open(paths[k]); !s.ok()) return s;
  }
  std::size_t next = names.size();
  for (std::size_t c = 0; c < cells.size() && !sweep; ++c) {
    if (!merge.cells[c]) continue;
    files[next++].stream() << NeesPlot(cells[c], *merge.cells[c]);
    if (!merge.cells[c]->estimators.empty()) {
      files[next++].stream() << AtePlot(spec, merge, static_cast<int>(c));
    }
  }
  files[0].stream() << merge.json;
  WriteShardsCsv(merge, files[1].stream());
  files[2].stream() << ReportHtml(spec, merge);
  if (sweep) {
    WriteResultsCsv(spec, merge, files[3].stream());
  } else {
    WriteCellsCsv(cells, merge, files[3].stream());
    WriteNeesCsv(cells, merge, files[4].stream());
  }
  for (auto& f : files) {
    if (Status s = f.Commit(); !s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace fullslam
