//! Typed errors for the whole crate.
//!
//! Every fallible public function returns [`Result`]; the CLI prints the `Display` form of
//! these as its one-line message, so each variant names the offending input or limit.

use thiserror::Error;

/// Everything that can go wrong in swarmcover.
#[derive(Debug, Error)]
pub enum Error {
    /// The world rectangle is empty, inverted or not finite.
    #[error("invalid world rectangle: {0}")]
    InvalidWorld(String),
    /// The grid has a zero dimension or is too large for the address space.
    #[error("invalid grid: {0}")]
    InvalidGrid(String),
    /// No agents were given.
    #[error("no agents: at least one agent position is required")]
    NoAgents,
    /// An agent position is NaN or infinite.
    #[error("agent {index} has a non-finite position ({x}, {y})")]
    NonFiniteAgent {
        /// Index of the agent in the input order.
        index: usize,
        /// The x coordinate as given.
        x: f64,
        /// The y coordinate as given.
        y: f64,
    },
    /// A density specification string or parameter is invalid.
    #[error("invalid density: {0}")]
    InvalidDensity(String),
    /// An image used as a density could not be read.
    #[error("cannot read density image {path}: {reason}")]
    Image {
        /// The path as given.
        path: String,
        /// What the decoder said.
        reason: String,
    },
    /// The time argument is not finite.
    #[error("time t = {0} is not finite")]
    NonFiniteTime(f64),
    /// No GPU adapter could be found although one was required.
    #[error(
        "no GPU adapter found{detail}; install a software Vulkan driver (apt-get install -y mesa-vulkan-drivers) \
         or use the CPU backend (--backend cpu)"
    )]
    NoAdapter {
        /// Extra detail, e.g. the WGPU_ADAPTER_NAME filter that matched nothing.
        detail: String,
    },
    /// The GPU device could not be created.
    #[error("cannot open GPU device on {adapter}: {reason}")]
    Device {
        /// The adapter name.
        adapter: String,
        /// The driver's reason.
        reason: String,
    },
    /// A buffer needed for this grid or agent count exceeds an adapter limit.
    #[error("{what} needs {needed} bytes but the adapter limit {limit} is {available} bytes")]
    LimitExceeded {
        /// Which buffer.
        what: String,
        /// Bytes needed.
        needed: u64,
        /// The wgpu limit's name.
        limit: &'static str,
        /// The adapter's value of that limit.
        available: u64,
    },
    /// The device was lost, a validation error occurred, or waiting for it timed out.
    #[error("GPU failure: {0}")]
    Gpu(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The path involved.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A scenario value is out of range or inconsistent.
    #[error("scenario: `{key}` {reason}")]
    Scenario {
        /// The offending key, dotted (e.g. `agents.count`, `controller.bgf.k0`).
        key: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A scenario file is not valid TOML or does not fit the schema (e.g. an unknown key).
    #[error("scenario {source_name}: {reason}")]
    ScenarioFile {
        /// The file path or preset name.
        source_name: String,
        /// The parser's message (it names the key and its line).
        reason: String,
        /// The unknown key, when that is the problem.
        key: Option<String>,
    },
    /// The user pressed Ctrl-C; everything written so far is whole.
    #[error("interrupted at t = {t:.2} s; the metrics and frames written so far are intact")]
    Interrupted {
        /// Simulated time of the step that was not run (s).
        t: f64,
    },
    /// The output directory holds another run's files.
    #[error("{dir} already holds files from another run ({found}); use --force to replace them or --out for another directory")]
    OutputExists {
        /// The directory.
        dir: String,
        /// Some of what is in it.
        found: String,
    },
    /// Another run holds the output directory's lock.
    #[error("{dir} is in use by another swarmcover run ({holder}); wait for it to end or use --out for another directory")]
    OutputLocked {
        /// The directory.
        dir: String,
        /// What the lock file says about the other run (process id, start time).
        holder: String,
    },
    /// With `--force`, a path the run would write holds a file no earlier run recorded.
    #[error("{dir} holds {found}, which no earlier run recorded in its manifest; --force replaces only recorded outputs, so move them away or use --out for another directory")]
    OutputUnrecorded {
        /// The directory.
        dir: String,
        /// Some of the files (relative to the directory).
        found: String,
    },
    /// A run stopped by a signal (Ctrl-C is SIGINT) after writing its outputs for the part
    /// that ran; the process should exit with `exit_code`.
    #[error("interrupted at t = {t:.2} s by {signal}; {dir} holds metrics.csv, summary.json, scenario.toml and the plots of the part that ran")]
    Stopped {
        /// The signal's name, e.g. `SIGINT`.
        signal: String,
        /// Simulated time reached (s).
        t: f64,
        /// The run's output directory.
        dir: String,
        /// The conventional exit status, 128 + the signal number (130 for SIGINT).
        exit_code: i32,
    },
    /// Malformed input data, such as a bad CSV row.
    #[error("{0}")]
    Input(String),
    /// A frame or plot could not be drawn or written.
    #[error("render: {0}")]
    Render(String),
    /// An input the GPU backend cannot compute exactly in its f32 / fixed-point arithmetic
    /// (the CPU backend may still take it); the message names the value and the limit.
    #[error("beyond the GPU backend's range: {0}")]
    BeyondGpuRange(String),
    /// An agent lies farther outside the world than
    /// [`crate::world::MAX_AGENT_REACH`] times the world's larger side.
    #[error(
        "agent {index} at ({x}, {y}) lies more than {reach} m outside the world \
         (1024 times its larger side); agents must be within that distance of it"
    )]
    AgentTooFar {
        /// Index of the agent in the input order.
        index: usize,
        /// The x coordinate as given.
        x: f64,
        /// The y coordinate as given.
        y: f64,
        /// The largest distance allowed outside the world on each axis (m).
        reach: f64,
    },
    /// A command needs more host memory than is available ([`crate::memory`]).
    #[error(
        "{what} needs about {} MiB but only {} MiB are available ({origin}); use a smaller \
         grid, or set SWARMCOVER_MEMORY_LIMIT to change the limit",
        needed >> 20,
        available >> 20
    )]
    OutOfMemory {
        /// What needs the memory.
        what: String,
        /// Bytes needed (estimated).
        needed: u64,
        /// Bytes available.
        available: u64,
        /// Where the available figure comes from.
        origin: String,
    },
    /// A sweep stopped by a signal: the runs in flight ended as interrupted (a rerun of the
    /// same command runs them again, and every run not finished).
    #[error("sweep stopped by {signal}: {done} of {total} runs are finished in {dir}; run the same command again to run the rest")]
    SweepStopped {
        /// The signal's name, e.g. `SIGINT`.
        signal: String,
        /// The sweep directory.
        dir: String,
        /// Runs finished (this time or before).
        done: usize,
        /// Runs in the sweep.
        total: usize,
        /// 128 + the signal number.
        exit_code: i32,
    },
    /// Some runs of a sweep failed; the others were run and tabled.
    #[error("sweep: {count} of {total} runs failed (first: {first_id}: {first_error}); their directories under {dir}/runs say why")]
    SweepFailed {
        /// Runs that failed.
        count: usize,
        /// Runs in the sweep.
        total: usize,
        /// The first failed run's id.
        first_id: String,
        /// Its error.
        first_error: String,
        /// The sweep directory.
        dir: String,
    },
    /// The allocator refused a buffer the up-front estimate allowed (another process took
    /// the memory, an address-space limit such as `ulimit -v`): see
    /// [`crate::memory::try_reserve`].
    #[error(
        "{what} needs about {} MiB and the allocator refused it ({reason}); use a smaller \
         grid or free memory",
        needed >> 20
    )]
    AllocationRefused {
        /// What needs the memory.
        what: String,
        /// Bytes asked for.
        needed: u64,
        /// The allocator's reason.
        reason: String,
    },
    /// Writing `run.mcap` failed (the file is then absent).
    #[error("cannot write MCAP file {path}: {reason}")]
    Mcap {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// An obstacle SPEC, shape or mask is invalid, or leaves no free space.
    #[error("invalid obstacles: {0}")]
    InvalidObstacles(String),
    /// An agent's position lies in an obstacle (a blocked cell, or its inflated margin).
    #[error("agent {index} at ({x}, {y}) lies inside an obstacle; start it in free space")]
    AgentInObstacle {
        /// Index of the agent in the input order.
        index: usize,
        /// The x coordinate as given.
        x: f64,
        /// The y coordinate as given.
        y: f64,
    },
    /// A feature the chosen backend does not implement yet; the message names it and what
    /// to use instead.
    #[error("not supported on this backend: {0}")]
    Unsupported(String),
    /// One world of a [`crate::BatchEngine`] call refused its step or failed in it: `source`
    /// is that world's error, of the type a single [`crate::Engine`] returns for it.
    #[error("world {world}: {source}")]
    InWorld {
        /// The world's index in the batch.
        world: usize,
        /// What went wrong there.
        #[source]
        source: Box<Error>,
    },
}

impl Error {
    /// The exit status for a command that ends with this error: the signal's status for a
    /// run stopped by a signal ([`Error::Stopped`]; 130 for [`Error::Interrupted`]), else 1.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Stopped { exit_code, .. } | Error::SweepStopped { exit_code, .. } => *exit_code,
            Error::Interrupted { .. } => 130,
            Error::InWorld { source, .. } => source.exit_code(),
            _ => 1,
        }
    }
}

/// Shorthand for `std::result::Result<T, swarmcover::Error>`.
pub type Result<T> = std::result::Result<T, Error>;
