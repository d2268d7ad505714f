// What granqd reads from and writes for Slurm's commands (service/slurm_executor.h), and the
// argument-vector command runner it uses (service/command.h): squeue's and scontrol's output
// as Slurm 22.05 prints it, sbatch --parsable's job id, shell quoting of the job scripts' paths,
// and the runner's exit codes, output and timeout.
#include <gtest/gtest.h>

#include <chrono>

#include "service/command.h"
#include "service/slurm_executor.h"

namespace granq::server {
namespace {

TEST(SlurmText, SqueueLinesByJobIdWithArrayTasks) {
  const auto jobs = ParseSqueue(
      "12|RUNNING|None\n"
      "13_0|COMPLETED|None\n"
      "13_1|PENDING|Resources\n"
      "\n"
      "  14|FAILED|NonZeroExitCode  \n"
      "garbage without separators\n");
  ASSERT_EQ(jobs.size(), 4u);
  EXPECT_EQ(jobs.at("12").state, "RUNNING");
  EXPECT_EQ(jobs.at("12").reason, "None");
  EXPECT_EQ(jobs.at("13_1").state, "PENDING");
  EXPECT_EQ(jobs.at("13_1").reason, "Resources");
  EXPECT_EQ(jobs.at("14").reason, "NonZeroExitCode");
  EXPECT_TRUE(ParseSqueue("").empty());
}

TEST(SlurmText, ScontrolShowJobGivesStateReasonAndExitCode) {
  const auto job = ParseScontrolJob(
      "JobId=9 JobName=granq-r1-0\n"
      "   UserId=root(0) GroupId=root(0) MCS_label=N/A\n"
      "   JobState=FAILED Reason=JobLaunchFailure Dependency=(null)\n"
      "   Requeue=1 Restarts=0 BatchFlag=1 Reboot=0 ExitCode=0:9\n");
  ASSERT_TRUE(job.has_value());
  EXPECT_EQ(job->state, "FAILED");
  EXPECT_EQ(job->reason, "JobLaunchFailure");
  EXPECT_EQ(job->exit_code, "0:9");
  EXPECT_FALSE(ParseScontrolJob("slurm_load_jobs error: Invalid job id specified\n"));
}

TEST(SlurmText, EndedStates) {
  for (const char* state : {"COMPLETED", "FAILED", "CANCELLED", "TIMEOUT", "NODE_FAIL", "PREEMPTED",
                            "OUT_OF_MEMORY", "BOOT_FAIL", "DEADLINE"}) {
    EXPECT_TRUE(SlurmStateEnded(state)) << state;
  }
  for (const char* state :
       {"PENDING", "RUNNING", "COMPLETING", "CONFIGURING", "SUSPENDED", "REQUEUED", ""}) {
    EXPECT_FALSE(SlurmStateEnded(state)) << state;
  }
}

TEST(SlurmText, SbatchParsableJobId) {
  EXPECT_EQ(ParseSbatchJobId("12345\n"), "12345");
  EXPECT_EQ(ParseSbatchJobId("12345;cluster\n"), "12345");
  EXPECT_EQ(ParseSbatchJobId(""), "");
  EXPECT_EQ(ParseSbatchJobId("sbatch: error: Batch job submission failed\n"), "");
  EXPECT_EQ(ParseSbatchJobId("12x\n"), "");
}

TEST(SlurmText, ShellQuotingSurvivesQuotesAndSpaces) {
  EXPECT_EQ(ShellQuoted("/shared/runs/r1"), "'/shared/runs/r1'");
  EXPECT_EQ(ShellQuoted("it's a $dir"), "'it'\\''s a $dir'");
  // sh reads it back as the same word.
  const std::string word = "a 'b' $c \"d\" `e`";
  const auto echoed =
      RunCommand({"sh", "-c", "printf %s " + ShellQuoted(word)}, std::chrono::seconds(10));
  ASSERT_TRUE(echoed.ok()) << echoed.Describe("sh");
  EXPECT_EQ(echoed.out, word);
}

TEST(Command, ExitCodesOutputsAndTimeout) {
  const auto ok = RunCommand({"sh", "-c", "echo out; echo err >&2"}, std::chrono::seconds(10));
  EXPECT_TRUE(ok.ok());
  EXPECT_EQ(ok.out, "out\n");
  EXPECT_EQ(ok.err, "err\n");
  const auto three = RunCommand({"sh", "-c", "echo nope >&2; exit 3"}, std::chrono::seconds(10));
  EXPECT_EQ(three.exit_code, 3);
  EXPECT_FALSE(three.ok());
  EXPECT_EQ(three.Describe("sbatch"), "sbatch exited 3: nope");
  // No shell: an argument is one word, whatever it holds.
  const auto literal = RunCommand({"printf", "%s", "$(id); rm -rf /"}, std::chrono::seconds(10));
  EXPECT_EQ(literal.out, "$(id); rm -rf /");
  const auto missing = RunCommand({"/nonexistent/sbatch"}, std::chrono::seconds(10));
  EXPECT_EQ(missing.exit_code, -1);
  EXPECT_NE(missing.Describe("sbatch").find("could not be run"), std::string::npos);
  const auto start = std::chrono::steady_clock::now();
  const auto slow = RunCommand({"sleep", "30"}, std::chrono::milliseconds(300));
  EXPECT_TRUE(slow.timed_out);
  EXPECT_FALSE(slow.ok());
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
}

}  // namespace
}  // namespace granq::server
