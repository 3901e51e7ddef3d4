#pragma once
// Parameter sweeps (docs/sweeps.md): a sweep file names a base scene and arrays of values for
// scene fields; the Cartesian product of those arrays is a list of state points, each run in
// its own directory holding a self-contained scene.toml. Points run locally as child processes
// (`densus run`) or as threads of this process (--in-process) with a job limit, cuda points as
// threads spread over the visible GPUs (gpu_placement.hpp) with a limit per GPU, or as Slurm
// job arrays (one point per task on CPUs, several points per task on one GPU).
//
// Everything is validated (every point's scene included) before anything is written; problems
// are InputError (exit 2 in the CLI).
#include <csignal>
#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/memory_budget.hpp"
#include "core/scene.hpp"
#include "gpu_placement.hpp"

namespace densus {

// One value of a sweep key: the TOML literal given to the scene parser as `key=literal`, and a
// short filesystem-safe label for the directory name.
struct SweepValue {
  std::string toml;   // e.g. `0.5`, `10.0`, `2`, `"rate"`
  std::string label;  // e.g. `0.5`, `10`, `2`, `rate`
};

struct SweepSpec {
  std::string path;                             // the sweep file (as given)
  std::string name;                             // [sweep] name, default the file's stem
  std::string basePath;                         // base scene, resolved against the sweep file
  std::vector<std::string> keys;                // [sweep.vary] keys, in file order
  std::vector<std::vector<SweepValue>> values;  // values[k]: the array of keys[k]
  std::vector<std::string> fixed;               // [sweep.set] as `key=literal`, file order
  // [sweep.slurm]: sbatch options (`--time=2:00:00`) that --slurm writes as #SBATCH lines of
  // the CPU array (sbatch, then sbatch_cpu) and of the GPU array (sbatch, then sbatch_gpu).
  std::vector<std::string> sbatchCpu, sbatchGpu;
};

struct SweepPoint {
  std::size_t index = 0;
  std::vector<SweepValue> values;  // one per SweepSpec::keys
  std::string directory;           // name of its run directory inside the sweep directory
  Scene scene;                     // the fully resolved scene of this point
};

// The CPU points that run at once (--jobs of them, the largest) share this machine's memory:
// throws InputError naming --jobs when even their least need exceeds `limit`
// (core/memory_budget.hpp), before any point starts. Points from a configuration file and CUDA
// points are not counted.
void checkConcurrentPointsFitInMemory(const std::vector<SweepPoint>& points, int jobs, const MemoryLimit& limit);

// Reads a sweep file: structure and value types only (scene fields are checked by expandSweep).
SweepSpec parseSweep(const std::string& tomlText, const std::string& path);
SweepSpec loadSweep(const std::string& path);

// The Cartesian product in file order, last key varying fastest; every point's scene is loaded
// and validated, and two points resolving to the same scene are an error.
std::vector<SweepPoint> expandSweep(const SweepSpec& spec);

// `003_phi=0.5_value=10_seed=2`: zero-padded index, then label=value per key (the last part of
// the dotted key, or the whole key where two keys end alike).
std::string pointDirectoryName(std::size_t index, std::size_t count,
                               const std::vector<std::string>& keys,
                               const std::vector<SweepValue>& values);

enum class PointStatus {
  Fresh,     // no outputs yet
  Killed,    // outputs but no completed summary.json: the run died, restart from scratch
  Finished,  // summary.json says "status": "completed"
  Jammed,    // summary.json says "status": "jammed": the flow stopped, a result like Finished
  Running,   // a live process holds the directory's run lock (another sweep, a densus run):
             // left alone, whatever its outputs say, so that its run.log is not truncated
};
PointStatus pointStatus(const std::filesystem::path& dir);
const char* toString(PointStatus status);
// The strain a point has reached, as --dry-run shows it: its summary's (finished, jammed), its
// last checkpoint's (killed, running), "-" with neither (fresh; killed without a checkpoint),
// "?" where the file cannot be read.
std::string pointStrain(const std::filesystem::path& dir, PointStatus status);

// The end strain a resume can move a point's run to (integrator.end_strain), 0 where the scene
// has [[stages]] or [oscillation], whose ends a resume does not move.
double movableEndStrain(const Scene& scene);

// What the same `densus sweep` does with a point, decided from its directory alone
// (docs/sweeps.md, "Resuming").
enum class PointAction {
  Run,           // fresh: its first run
  Restart,       // outputs but no checkpoint to go on from, or --force: densus run --force
  Resume,        // stopped with a checkpoint: densus run --resume, to endStrain
  ShearOn,       // completed short of its scene's end strain: resumed from its last checkpoint
  Skip,          // completed (at its scene's end strain)
  SkipJammed,    // jammed: a result
  LeaveRunning,  // another process holds its run lock (also with --force)
};
struct PointPlan {
  PointAction action = PointAction::Run;
  // Resume, ShearOn: the end strain it goes on to (--end-strain), the scene's; 0 (with [[stages]]
  // or [oscillation]): the checkpoint's.
  double endStrain = 0;
};
// `force` reruns every point but one another process runs.
PointPlan planPoint(const std::filesystem::path& dir, const Scene& scene, bool force);
// Resume or ShearOn: the run goes on from its checkpoint (densus run --resume).
bool resumes(const PointPlan& plan);
// The command line of the child process that carries out `plan` (Run, Restart, Resume, ShearOn):
// `densus run DIR/scene.toml --out DIR [--force]`, or `densus run --resume DIR` with the scene's
// backend options and, where the plan has one, `--end-strain`.
std::vector<std::string> pointCommandLine(const std::string& executable, const std::filesystem::path& dir,
                                          const Scene& scene, const PointPlan& plan);

// OMP threads of a point's child process: backend.threads, or 1 where it is 0 (the OpenMP
// default would give every concurrent job all cores).
int pointThreads(const Scene& scene);

// Refuses (InputError) a point directory whose scene.toml differs from the expansion, unless
// `force`: its outputs would not belong to this sweep. A larger integrator.end_strain (a run of
// one stage) is the one difference allowed: its run shears on to it; a smaller one is refused.
// Reads only.
void checkExistingPoints(const std::filesystem::path& sweepDir,
                         const std::vector<SweepPoint>& points, bool force);

// A point whose run lies in a directory of an earlier expansion of the sweep: new values in
// [sweep.vary] renumber the points after them (000_phi=0.5_seed=2 becomes 001_...), and the
// sweep moves their runs to the new names instead of running them again.
struct RenumberedPoint {
  std::size_t index;              // the point (SweepPoint::index)
  std::filesystem::path from, to;  // its run's directory, and the point's
};
// For each point without a directory, the directory of the sweep that no point names and holds
// its scene, its end strain aside (checkExistingPoints then allows only a larger one). Reads only.
std::vector<RenumberedPoint> renumberedPoints(const std::filesystem::path& sweepDir,
                                              const std::vector<SweepPoint>& points);
// Moves them (InputError, nothing moved, if another process runs one), a line each to `log`.
void renamePoints(const std::vector<RenumberedPoint>& moves, std::ostream& log);

// Creates the point directories with their scene.toml and writes sweep.json (atomically).
void writeSweepFiles(const std::filesystem::path& sweepDir, const SweepSpec& spec,
                     const std::vector<SweepPoint>& points);

// The Slurm job-array script of CPU points: task k runs the directory on line k+1 of
// tasks.txt, skipping it when completed and restarting it (--force) when it holds a killed run.
// With `rerunAll` every task reruns its point from scratch (densus sweep --slurm --force).
std::string slurmScript(const std::filesystem::path& sweepDir, const std::string& name,
                        const std::vector<SweepPoint>& points, const std::string& executable,
                        bool rerunAll = false, const std::vector<std::string>& sbatch = {});

// How the job array of cuda points asks for its GPUs.
struct SlurmGpuOptions {
  std::string gres = kDefaultGres;            // #SBATCH --gres of every task (--gres)
  int pointsPerTask = kDefaultPointsPerTask;  // --points-per-task
  std::optional<int> runsPerGpu;              // --runs-per-gpu in the tasks; default pointsPerTask
  std::vector<std::string> sbatch;            // further #SBATCH lines (SweepSpec::sbatchGpu)
};
// The Slurm job-array script of cuda points: task k asks for `gres` and runs the directories on
// lines k*P+1 to (k+1)*P of gpu_tasks.txt (P = pointsPerTask) as one `densus sweep --run-dirs`,
// whose in-process points share the GPUs Slurm gave the task and skip, resume or restart as a
// local sweep does. `points` are the cuda points only.
std::string slurmGpuScript(const std::filesystem::path& sweepDir, const std::string& name,
                           const std::vector<SweepPoint>& points, const std::string& executable,
                           bool rerunAll = false, const SlurmGpuOptions& gpu = {});
// Throws InputError when a script of the sweep (sweep.slurm, sweep_gpu.slurm) was edited since
// densus wrote it: its last line's hash no longer matches. Writing the sweep again would throw
// the edits away, so nothing is written.
void checkSlurmScriptsUnedited(const std::filesystem::path& sweepDir);
// Writes tasks.txt and sweep.slurm for the CPU points (line k: absolute directory of the k-th
// of them), gpu_tasks.txt and sweep_gpu.slurm for the cuda points, and removes the pair a sweep
// without such points does not need (an older one would run stale lines); refuses as
// checkSlurmScriptsUnedited does, before writing. Each script ends with the hash of its lines.
// Returns the scripts.
std::vector<std::filesystem::path> writeSlurmFiles(const std::filesystem::path& sweepDir, const std::string& name,
                                                   const std::vector<SweepPoint>& points,
                                                   const std::string& executable, bool rerunAll = false,
                                                   const SlurmGpuOptions& gpu = {},
                                                   const std::vector<std::string>& cpuSbatch = {});

// The points of `densus sweep --run-dirs`: each directory (as written by densus sweep) with the
// scene of its scene.toml, in the order given; directory is the absolute path. InputError for a
// directory without scene.toml, a scene that does not load, or a directory given twice.
std::vector<SweepPoint> pointsFromDirectories(const std::vector<std::string>& directories);

struct LocalRunCounts {
  std::size_t done = 0, skipped = 0, failed = 0;
  // Points whose run jammed (exit code 5), in this sweep or before it (then skipped, like
  // completed ones): their directories and the strain each jammed at.
  std::vector<std::pair<std::string, double>> jammed;
  // After a stop signal: points that stopped with a checkpoint (exit code 4), that stopped in
  // their initial relaxation with nothing written (exit code 4, no checkpoint), and points not
  // started; the same command resumes or starts them.
  std::size_t stopped = 0, stoppedBeforeFirstStep = 0, notStarted = 0;
  // Points that another process was running when this sweep looked (PointStatus::Running):
  // not touched; the same command picks them up once that process has ended.
  std::size_t runningElsewhere = 0;
};
// Runs the unfinished points, at most `jobs` child processes at a time; each is
// `executable run DIR/scene.toml --out DIR [--force]` with OMP_NUM_THREADS = pointThreads and
// its output in DIR/run.log. `force` reruns finished points too. Progress goes to `log`.
// With `inProcess` (and for every point on backend.name = "cuda") a point runs in a thread of
// this process instead, with the same log file and the same exit codes.
// `jobs` limits the CPU points; cuda points take a slot of `gpus` instead (GpuSlots: at most
// runsPerGpu on each of the devices), run on that device and say which in their start line.
// Cuda points to run with gpus.devices = 0 are InputError, before anything starts.
struct GpuPool {
  int devices = 0;     // visible CUDA devices (cudaDeviceCount)
  int runsPerGpu = 1;  // runsPerGpu()
};
LocalRunCounts runSweepLocally(const std::filesystem::path& sweepDir,
                               const std::vector<SweepPoint>& points,
                               const std::string& executable, int jobs, bool force,
                               std::ostream& log, bool inProcess = false,
                               const volatile std::sig_atomic_t* stopRequested = nullptr,
                               const GpuPool& gpus = {});

struct SweepOptions {
  std::string sweepPath;
  std::string outDir = "runs";  // the sweep goes into outDir/<name>
  int jobs = 1;  // CPU points at once
  // Cuda points at once on each visible GPU; default runsPerGpu()'s (min(16, cores / GPUs)).
  std::optional<int> runsPerGpu;
  // --slurm: the job array of cuda points (SlurmGpuOptions); only with --slurm.
  std::optional<int> pointsPerTask;
  std::optional<std::string> gres;
  // Run these point directories (a task of sweep_gpu.slurm) instead of a sweep file.
  std::vector<std::string> runDirs;
  bool slurm = false;
  bool dryRun = false;
  bool force = false;
  // Points as threads of this process instead of child processes; always so for points on
  // backend.name = "cuda", whose runs then share each GPU's context and overlap on it (separate
  // processes without MPS time-slice the GPU: bench/RESULTS.md, concurrent runs).
  bool inProcess = false;
  std::string executable;  // the densus program the points run with
  // Set by a signal handler to the signal's number: in-process runs stop after their current step
  // with a checkpoint, and child-process points are sent the same signal (a signal to the sweep
  // alone, `kill PID`, reaches no child; one to the process group reaches them twice, which a run
  // takes as one request).
  const volatile std::sig_atomic_t* stopRequested = nullptr;
};
// The `densus sweep` command: returns the exit code (0, jammed points included; 1 when a point
// failed; 4 when none failed but a stop signal left points stopped with a checkpoint or not
// started); bad input
// throws InputError before anything is written.
int runSweepCommand(const SweepOptions& options, std::ostream& out, std::ostream& log);

}  // namespace densus
