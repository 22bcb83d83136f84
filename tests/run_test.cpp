// The run machinery (include/odm/run, io/durable_file.hpp): checked and atomic files, the progress
// log's one column table, the run directory's lock, the stop signal, and the checked metadata reader.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "odm/io/durable_file.hpp"
#include "odm/run/progress_log.hpp"
#include "odm/run/run_checkpoint.hpp"
#include "odm/run/run_directory.hpp"
#include "odm/run/stop_signal.hpp"
#include "support/error_of.hpp"

namespace fs = std::filesystem;
using namespace odm;
using odm::test::error_of;

namespace {

struct Stats {
  long iteration;
  double loss;
};

std::vector<run::Column<Stats>> columns() {
  return {{"iter", [](const Stats& s) { return double(s.iteration); }, run::integer},
          {"loss", [](const Stats& s) { return s.loss; }}};
}

fs::path scratch(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("odm_run_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Runs f in a child process with RLIMIT_FSIZE = limit bytes; returns the child's exit status
// (f's return value), or 100 + signal if a signal ended it.
template <class F>
int with_file_size_limit(rlim_t limit, F&& f) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    rlimit rl{limit, limit};
    ::setrlimit(RLIMIT_FSIZE, &rl);
    ::_exit(f());
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 100 + WTERMSIG(status);
}

}  // namespace

TEST(DurableFile, ReplacesAtomicallyAndKeepsTheOldFileWhenTheWriteFails) {
  const fs::path dir = scratch("atomic");
  const std::string file = (dir / "a.txt").string();
  io::write_file_atomically(file, "first\n");
  EXPECT_EQ(slurp(file), "first\n");
  // A file-size limit below the new contents: the write fails with a message (not SIGXFSZ), the
  // old contents stay, and no temporary is left behind.
  const int status = with_file_size_limit(100, [&] {
    try {
      io::write_file_atomically(file, std::string(4096, 'x'));
      return 1;
    } catch (const IoError& e) {
      return std::string(e.what()).find("File too large") != std::string::npos ? 0 : 2;
    }
  });
  EXPECT_EQ(status, 0);
  EXPECT_EQ(slurp(file), "first\n");
  for (const auto& e : fs::directory_iterator(dir)) EXPECT_EQ(e.path().filename(), "a.txt");
}

TEST(DurableFile, AnAppendThatDoesNotFitLeavesNoHalfRow) {
  const fs::path dir = scratch("append");
  const std::string file = (dir / "log.csv").string();
  const int status = with_file_size_limit(50, [&] {
    io::AppendFile log(file);
    log.append("0123456789012345678901234567890123456789\n");  // 41 bytes: fits
    try {
      log.append("0123456789012345678901234567890123456789\n");  // would end at 82
      return 1;
    } catch (const IoError&) {
      return 0;
    }
  });
  EXPECT_EQ(status, 0);
  EXPECT_EQ(slurp(file), "0123456789012345678901234567890123456789\n");
}

TEST(DurableFile, UnreadableFilesAreNamedForWhatTheyAre) {
  const fs::path dir = scratch("reasons");
  EXPECT_NE(io::unreadable_reason((dir / "none").string()).find("no file"), std::string::npos);
  EXPECT_NE(io::unreadable_reason(dir.string()).find("is a directory"), std::string::npos);
  EXPECT_NE(error_of<ValueError>([&] { io::read_text_file(dir.string(), "--config"); })
                .find("--config: '" + dir.string() + "' is a directory"),
            std::string::npos);
  const std::string big = (dir / "big").string();
  io::write_file_atomically(big, std::string(2000, 'a'));
  EXPECT_NE(error_of<ValueError>([&] { io::read_text_file(big, "--config", 1000); }).find("larger than 1000"),
            std::string::npos);
  if (::geteuid() != 0) {  // root reads anything
    const std::string locked = (dir / "locked").string();
    io::write_file_atomically(locked, "x");
    fs::permissions(locked, fs::perms::none);
    EXPECT_NE(io::unreadable_reason(locked).find("Permission denied"), std::string::npos);
  }
}

TEST(ProgressLog, OneTableWritesTheHeaderAndRowsAndReadsThemBack) {
  const fs::path dir = scratch("log");
  const std::string file = (dir / "progress.csv").string();
  {
    run::ProgressLog<Stats> log(file, columns());
    log.start();
    for (long i = 1; i <= 5; ++i) log.append({i, 0.5 * double(i)});
  }
  EXPECT_EQ(slurp(file), "iter,loss\n1,0.5\n2,1\n3,1.5\n4,2\n5,2.5\n");
  run::ProgressLog<Stats> resumed(file, columns());
  resumed.resume(3);  // the checkpoint was at iteration 3: rows 4 and 5 are done again
  EXPECT_EQ(slurp(file), "iter,loss\n1,0.5\n2,1\n3,1.5\n");
  resumed.append({4, 7});
  EXPECT_EQ(resumed.column("loss"), (std::vector<double>{0.5, 1, 1.5, 7}));
  EXPECT_EQ(slurp(file), "iter,loss\n1,0.5\n2,1\n3,1.5\n4,7\n");
  EXPECT_NE(error_of<ValueError>([&] { (void)resumed.column("nope"); }).find("no column 'nope'"),
            std::string::npos);
  // Resumed into a folder without a log: a new one, header only.
  run::ProgressLog<Stats> elsewhere((dir / "other.csv").string(), columns());
  elsewhere.resume(3);
  EXPECT_EQ(slurp(dir / "other.csv"), "iter,loss\n");
  EXPECT_EQ(elsewhere.rows(), 0u);
}

TEST(ProgressLog, DamagedLogsAreRefusedByLineAndLeftAsTheyWere) {
  const fs::path dir = scratch("damaged");
  const std::string file = (dir / "progress.csv").string();
  const std::pair<std::string, std::string> cases[] = {
      {"iter,loss\n1,0.5\n2,12abc\n", ":3: '12abc' is not a number"},
      {"iter,loss\n1\n", ":2: 1 fields, the log has 2 columns"},
      {"iter,loss,extra\n1,2,3\n", ":1: the header is not this trainer's columns"},
      {"", "empty: no header"},
      {std::string("iter,loss\n1,\x01\x02\n"), ":2: '\\x01\\x02' is not a number"},
  };
  for (const auto& [text, message] : cases) {
    io::write_file_atomically(file, text);
    run::ProgressLog<Stats> log(file, columns());
    EXPECT_NE(error_of<ValueError>([&] { log.resume(10); }).find(message), std::string::npos) << message;
    EXPECT_EQ(slurp(file), text);
  }
}

TEST(ProgressLog, AResumeOnAFullDiskKeepsTheLog) {
  const fs::path dir = scratch("fullresume");
  const std::string file = (dir / "progress.csv").string();
  std::string text = "iter,loss\n";
  for (int i = 1; i <= 100; ++i) text += std::to_string(i) + ",1\n";
  io::write_file_atomically(file, text);
  const int status = with_file_size_limit(64, [&] {
    run::ProgressLog<Stats> log(file, columns());
    try {
      log.resume(50);
      return 1;
    } catch (const IoError&) {
      return 0;
    }
  });
  EXPECT_EQ(status, 0);
  EXPECT_EQ(slurp(file), text);
}

TEST(RunDirectory, ASecondRunIsRefusedAndStaleTemporariesAreRemoved) {
  const fs::path dir = scratch("rundir");
  io::write_file_atomically((dir / "checkpoint.safetensors.tmp.999999").string(), "half");
  io::write_file_atomically((dir / "progress.csv.tmp").string(), "half");
  io::write_file_atomically((dir / "keep.tmp.notapid").string(), "mine");
  {
    run::RunDirectory held(dir.string());
    EXPECT_EQ(held.removed_temporaries().size(), 2u);
    EXPECT_TRUE(fs::exists(dir / "keep.tmp.notapid"));
    EXPECT_FALSE(fs::exists(dir / "progress.csv.tmp"));
    // flock() locks are per open file: a second RunDirectory in this process is refused too, as
    // another process would be.
    const std::string message = error_of<ValueError>([&] { run::RunDirectory second(dir.string()); });
    EXPECT_NE(message.find("is in use by another odm run (pid " + std::to_string(::getpid()) + ")"),
              std::string::npos) << message;
  }
  run::RunDirectory again(dir.string());  // released with the first
  io::write_file_atomically((dir / "file").string(), "x");
  EXPECT_NE(error_of<ValueError>([&] { run::RunDirectory d((dir / "file").string()); }).find("not a directory"),
            std::string::npos);
}

TEST(StopSignal, TheFirstSignalAsksToStopTheSecondEndsTheProcess) {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      run::StopSignal stop;
      ::raise(sig);
      if (!stop.requested() || stop.signal() != sig) ::_exit(3);
      ::raise(sig);  // the second: exits with 128 + sig
      ::_exit(4);
    }
    int status = 0;
    ::waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status)) << sig;
    EXPECT_EQ(WEXITSTATUS(status), 128 + sig) << sig;
  }
}

TEST(StopSignal, AnInheritedIgnoreIsKept) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::signal(SIGHUP, SIG_IGN);  // as nohup leaves it
    {
      run::StopSignal stop;
      ::raise(SIGHUP);
      if (stop.requested()) ::_exit(3);
    }
    struct sigaction now {};
    ::sigaction(SIGHUP, nullptr, &now);
    ::_exit(now.sa_handler == SIG_IGN ? 0 : 4);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

TEST(RunMetadata, HostileValuesAreNamedWithTheKeyAndTheRange) {
  const run::RunMetadata m({{"odm.iteration", "12abc"},
                            {"odm.big", "99999999999999999999999"},
                            {"odm.rng", "garbage \x01"},
                            {"n.mean", "0 1"},
                            {"n.var", "1 1"},
                            {"n.count", ""},
                            {"m.mean", "0"},
                            {"m.var", "-1"},
                            {"m.count", "3"}},
                           "ckpt");
  auto message = [&](auto f) { return error_of<io::CheckpointError>(f); };
  EXPECT_NE(message([&] { m.integer("odm.iteration", 0, 10); })
                .find("ckpt: metadata 'odm.iteration' is '12abc', not a whole number in [0, 10]"),
            std::string::npos);
  EXPECT_NE(message([&] { m.integer("odm.big", 0, 10); }).find("not a whole number"), std::string::npos);
  EXPECT_NE(message([&] { m.text("odm.body"); }).find("no 'odm.body'"), std::string::npos);
  std::mt19937_64 rng;
  EXPECT_NE(message([&] { m.engine("odm.rng", rng); }).find("'garbage \\x01'"), std::string::npos);
  EXPECT_NE(message([&] { m.normaliser("n", 2); }).find("'n.count' holds 0 numbers, expected 1"),
            std::string::npos);
  EXPECT_NE(message([&] { m.normaliser("n", 3); }).find("'n.mean' holds 2 numbers, expected 3"),
            std::string::npos);
  EXPECT_NE(message([&] { m.normaliser("m", 1); }).find("non-negative"), std::string::npos);
  std::ostringstream good;
  good << std::mt19937_64(7);
  run::RunMetadata ok({{"odm.rng", good.str()}}, "ckpt");
  ok.engine("odm.rng", rng);
  EXPECT_EQ(rng, std::mt19937_64(7));
}
