// The command line's progress line in a log file: a line per output.log_interval of strain from
// the records, and a line after a quiet spell from the steps alone, so that a run crawling
// towards jamming (no record for a long time) still says where it is and how slowly it moves.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>
#include <vector>

#include "app/progress.hpp"

namespace densus {
namespace {

std::vector<std::string> linesOf(std::FILE* f) {
  std::fflush(f);
  std::rewind(f);
  std::vector<std::string> lines;
  char buffer[512];
  while (std::fgets(buffer, sizeof buffer, f)) lines.emplace_back(buffer);
  return lines;
}

RunProgress event(RunProgress::Event e, double strain, double rate, const ObservableRecord* record) {
  RunProgress p;
  p.event = e;
  p.step = static_cast<std::int64_t>(strain * 1000);
  p.strain = strain;
  p.endStrain = 10;
  p.logInterval = 1;
  p.shearRate = rate;
  p.record = record;
  return p;
}

TEST(ProgressLine, RecordsPrintOncePerLogInterval) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  auto line = progressLine(f, false);
  line(event(RunProgress::Event::Started, 0, 0, nullptr));
  ObservableRecord r;
  r.shear_rate = 0.25;
  r.rheology.eta_r = 12.5;
  for (double strain : {0.5, 1.0, 1.5, 2.0}) line(event(RunProgress::Event::Record, strain, 0.25, &r));
  const auto lines = linesOf(f);
  ASSERT_EQ(lines.size(), 2u);  // at strain 1 and 2
  EXPECT_NE(lines[0].find("strain 1.0000/10"), std::string::npos) << lines[0];
  EXPECT_NE(lines[0].find("rate 0.25  eta_r 12.5"), std::string::npos) << lines[0];
  std::fclose(f);
}

TEST(ProgressLine, StepsWithoutRecordsPrintOnlyAfterAQuietSpell) {
  {  // the default quiet spell (a minute): steps alone print nothing in a test's few microseconds
    std::FILE* f = std::tmpfile();
    auto line = progressLine(f, false);
    line(event(RunProgress::Event::Started, 0, 0, nullptr));
    for (int k = 1; k <= 100; ++k) line(event(RunProgress::Event::Step, 1e-6 * k, 1e-5, nullptr));
    EXPECT_TRUE(linesOf(f).empty());
    std::fclose(f);
  }
  {  // no quiet spell: every step prints, with its own shear rate and no eta_r before any record
    std::FILE* f = std::tmpfile();
    auto line = progressLine(f, false, 0);
    line(event(RunProgress::Event::Started, 0, 0, nullptr));
    line(event(RunProgress::Event::Step, 1e-6, 3e-5, nullptr));
    ObservableRecord r;
    r.rheology.eta_r = 40;
    line(event(RunProgress::Event::Step, 2e-6, 2e-5, &r));
    const auto lines = linesOf(f);
    ASSERT_EQ(lines.size(), 2u);
    EXPECT_NE(lines[0].find("rate 3e-05  eta_r -"), std::string::npos) << lines[0];
    EXPECT_NE(lines[1].find("rate 2e-05  eta_r 40"), std::string::npos) << lines[1];
    std::fclose(f);
  }
}

// The time left comes from the strain gained since the start; with none gained (the strain
// stayed or ran backwards: a stress far below the repulsion's) it is unknown, not 0 s.
TEST(ProgressLine, TheTimeLeftIsUnknownUntilTheStrainHasGrown) {
  std::FILE* f = std::tmpfile();
  auto line = progressLine(f, false, 0);
  line(event(RunProgress::Event::Started, 0.5, 0, nullptr));
  line(event(RunProgress::Event::Step, 0.5, 0, nullptr));
  line(event(RunProgress::Event::Step, 0.47, -2e-5, nullptr));
  line(event(RunProgress::Event::Step, 0.6, 1e-5, nullptr));
  const auto lines = linesOf(f);
  ASSERT_EQ(lines.size(), 3u);
  EXPECT_NE(lines[0].find("left -\n"), std::string::npos) << lines[0];
  EXPECT_NE(lines[1].find("strain 0.4700/10"), std::string::npos) << lines[1];
  EXPECT_NE(lines[1].find("left -\n"), std::string::npos) << lines[1];
  EXPECT_NE(lines[2].find(" s\n"), std::string::npos) << lines[2];
  EXPECT_EQ(lines[2].find("left -"), std::string::npos) << lines[2];
  std::fclose(f);
}

// The initial relaxation (minutes for 10^5 particles near jamming) says where it is after a quiet
// spell, like a crawling run; one that ends within it says nothing.
TEST(ProgressLine, ALongRelaxationSaysWhereItIs) {
  RunProgress p;
  p.event = RunProgress::Event::Relaxing;
  p.relaxationIteration = 300;
  p.relaxationMaxIterations = 200000;
  p.relaxationMinGap = -0.0625;
  {
    std::FILE* f = std::tmpfile();
    auto line = progressLine(f, false);
    line(p);
    EXPECT_TRUE(linesOf(f).empty());
    std::fclose(f);
  }
  std::FILE* f = std::tmpfile();
  auto line = progressLine(f, false, 0);
  line(p);
  const auto lines = linesOf(f);
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0], "relaxing the initial state: iteration 300 of at most 200000, min gap -0.0625\n");
  std::fclose(f);
}

}  // namespace
}  // namespace densus
