// `vasculab results [--trainee ID] [--scenario ID] [--db FILE] [--json]`: each trainee's progress.
#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "cli_journal.h"
#include "vasculab/common/error.h"
#include "vasculab/common/strings.h"
#include "vasculab/scenarios/results.h"

namespace vasculab {

namespace {

using json = nlohmann::ordered_json;

int reached_count(const SessionRecord& s) {
  int n = 0;
  for (const auto& t : s.targets) n += t.reached ? 1 : 0;
  return n;
}

json session_json(const SessionRecord& s) {
  json targets = json::array(), criteria = json::array();
  for (const auto& t : s.targets)
    targets.push_back({{"name", t.name}, {"reached", t.reached}, {"time_s", t.reached ? json(t.time_s) : json(nullptr)}});
  for (const auto& c : s.criteria)
    criteria.push_back({{"criterion", c.criterion},
                        {"value", c.value},
                        {"threshold", c.threshold},
                        {"passed", c.passed},
                        {"weight", c.weight}});
  return {{"id", s.id},
          {"started_at", s.started_at},
          {"scenario_id", s.scenario_id},
          {"scenario_title", s.scenario_title},
          {"scenario_version", s.scenario_version},
          {"score", s.score},
          {"duration_s", s.duration_s},
          {"all_targets_reached", s.all_targets_reached},
          {"targets_reached", reached_count(s)},
          {"targets_total", s.targets.size()},
          {"targets", targets},
          {"criteria", criteria},
          {"seed", s.seed},
          {"build_id", s.build_id},
          {"journal_path", s.journal_path}};
}

}  // namespace

void register_results_command(CLI::App& app) {
  struct Args {
    std::string trainee, scenario, db;
    bool json = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* sub = app.add_subcommand(
      "results",
      "Show each trainee's progress from the results database: per session the date (UTC), scenario, score (0-100), "
      "targets reached and procedure time (s), and the trend (first vs last score, best). The database is --db, else "
      "$XDG_DATA_HOME/vasculab/results.sqlite (~/.local/share/vasculab/results.sqlite); the schema is in "
      "scenarios/RESULTS.md.");
  sub->add_option("--trainee", a->trainee, "only this trainee (a pseudonymous id)");
  sub->add_option("--scenario", a->scenario, "only sessions of this scenario id");
  sub->add_option("--db", a->db, "the results database file");
  sub->add_flag("--json", a->json, "print JSON");
  sub->callback([a] {
    const std::filesystem::path path = a->db.empty() ? default_results_db_path() : std::filesystem::path(a->db);
    std::optional<std::string> scenario;
    if (!a->scenario.empty()) scenario = a->scenario;
    std::vector<TraineeProgress> progress;
    const bool exists = std::filesystem::exists(path);
    if (!a->db.empty() && !exists)
      throw InputError("--db", "'" + a->db + "' does not exist (sessions are stored there by vasculab run --db)");
    if (exists) {
      const ResultsDb db = ResultsDb::open(path);
      std::vector<std::string> who;
      if (!a->trainee.empty()) who.push_back(a->trainee);
      else who = db.trainees();
      for (const auto& t : who) {
        TraineeProgress p = db.trainee_progress(t, scenario);
        if (p.sessions.empty() && a->trainee.empty()) continue;  // none of this scenario
        progress.push_back(std::move(p));
      }
    }
    if (a->json) {
      json trainees = json::array();
      for (const auto& p : progress) {
        json sessions = json::array();
        for (const auto& s : p.sessions) sessions.push_back(session_json(s));
        json trend = nullptr;
        if (!p.sessions.empty())
          trend = {{"sessions", p.sessions.size()},
                   {"first_score", p.first_score},
                   {"last_score", p.last_score},
                   {"change", p.last_score - p.first_score},
                   {"best_score", p.best_score},
                   {"best_session", p.best_session}};
        trainees.push_back({{"trainee", p.trainee}, {"sessions", sessions}, {"trend", trend}});
      }
      std::cout << json{{"db", path.string()}, {"exists", exists}, {"trainees", trainees}}.dump(2) << "\n";
      return;
    }
    if (!exists) {
      std::cout << "no results yet: " << path.string() << " does not exist (vasculab run stores each session there)\n";
      return;
    }
    std::cout << "results database " << path.string() << "\n";
    if (progress.empty()) std::cout << "no sessions" << (scenario ? " of scenario " + *scenario : std::string()) << "\n";
    for (const auto& p : progress) {
      std::cout << "\ntrainee " << p.trainee << ": ";
      if (p.sessions.empty()) {
        std::cout << "no sessions\n";
        continue;
      }
      const double change = p.last_score - p.first_score;
      std::cout << p.sessions.size() << " session" << (p.sessions.size() == 1 ? "" : "s") << ", score first "
                << format_number(p.first_score, 4) << ", last " << format_number(p.last_score, 4) << " ("
                << (change >= 0 ? "+" : "") << format_number(change, 4) << "), best " << format_number(p.best_score, 4)
                << "\n";
      std::cout << "  date                  scenario              score  targets   time (s)\n";
      for (const auto& s : p.sessions) {
        char line[160];
        const std::string targets = std::to_string(reached_count(s)) + "/" + std::to_string(s.targets.size());
        std::snprintf(line, sizeof line, "  %-20s  %-20s  %5.1f  %-7s  %9.1f\n", s.started_at.c_str(), s.scenario_id.c_str(),
                      s.score, targets.c_str(), s.duration_s);
        std::cout << line;
      }
    }
  });
}

}  // namespace vasculab
