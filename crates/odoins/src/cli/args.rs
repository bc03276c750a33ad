//! The command line's arguments (clap), one struct per subcommand.

use super::*;

#[derive(Parser, Debug)]
#[command(
    name = "odoins",
    version,
    about = "Odometer-aided strapdown INS in-motion alignment (Gao et al. 2018)"
)]
pub(super) struct Cli {
    #[command(subcommand)]
    pub(super) command: Command,
}

#[derive(Subcommand, Debug)]
pub(super) enum Command {
    /// Simulate a scenario and run the whole pipeline; prints estimates beside the truth.
    Run(RunArgs),
    /// Simulate a scenario and write imu.csv, odo.csv, truth.csv, truth.json,
    /// scenario.toml and sensors.toml (and gnss.csv when the scenario has `[gnss]`).
    Simulate(SimulateArgs),
    /// Run the pipeline on recorded data (reads no truth).
    Align(AlignArgs),
    /// Segments, observability metrics and per-state verdicts of recorded data.
    Observe(ObserveArgs),
    /// Scenario files.
    Scenario(ScenarioArgs),
    /// Seeded runs in parallel: RMS error and mean NEES per state against the filter's σ.
    Montecarlo(MonteCarloArgs),
    /// Predict the accuracy a scenario's drive gives (the filter linearised about its
    /// noise-free truth), and with --targets the shortest change that reaches them.
    Plan(crate::plan::PlanArgs),
    /// Many drives in parallel from a manifest: one report each and summary.csv
    /// (exit 0 all ok, 3 some degraded, 1 some failed, 2 bad manifest).
    Batch(crate::batch::BatchArgs),
    /// SVG figures of a history file written by `run`, `align` or `observe --history`.
    Plot(PlotArgs),
}

#[derive(Args, Debug)]
pub(super) struct HistoryArgs {
    /// Write the time history here (CSV, one row per history epoch; see README "History").
    #[arg(long)]
    pub(super) history: Option<PathBuf>,
    /// Interval between history rows (s), a whole number of samples.
    #[arg(long, default_value_t = history::DEFAULT_EVERY_S, allow_negative_numbers = true)]
    pub(super) history_every_s: f64,
}

#[derive(Args, Debug)]
pub(super) struct PlotArgs {
    /// The history CSV.
    pub(super) history: PathBuf,
    /// Output directory for the SVG figures (created if missing).
    #[arg(long)]
    pub(super) out: PathBuf,
}

#[derive(Args, Debug)]
pub(super) struct RunArgs {
    /// Scenario TOML (default: the embedded paper_table1, self-contained).
    #[arg(long)]
    pub(super) config: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub(super) report: Option<PathBuf>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    pub(super) seed: u64,
    /// No table on stdout.
    #[arg(long)]
    pub(super) quiet: bool,
    /// Exit 0 even when the health is `degraded` or `failed`.
    #[arg(long)]
    pub(super) allow_degraded: bool,
    #[command(flatten)]
    pub(super) history: HistoryArgs,
    /// Write SVG figures of the run into this directory (created if missing).
    #[arg(long)]
    pub(super) plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub(super) struct SimulateArgs {
    /// Scenario TOML (default: the embedded paper_table1).
    #[arg(long)]
    pub(super) config: Option<PathBuf>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    pub(super) seed: u64,
    /// Output directory (created if missing).
    #[arg(long)]
    pub(super) out: PathBuf,
    /// No summary on stdout.
    #[arg(long)]
    pub(super) quiet: bool,
}

#[derive(Args, Debug)]
pub(super) struct InputArgs {
    /// IMU CSV (`-`: standard input): `t_s` and increments `dtheta_{x,y,z}_rad,
    /// dv_{x,y,z}_mps` or rates `gyro_{x,y,z}_radps, acc_{x,y,z}_mps2`; or a
    /// KF-GINS text file (`--imu-format kf-gins`); or a ROS 2 MCAP log.
    #[arg(long)]
    pub(super) imu: PathBuf,
    /// Odometer CSV (`-`: standard input): `t_s` and `speed_mps` (or `dist_m`
    /// increments, or `cum_dist_m`); or a ROS 2 MCAP log (may be the IMU's).
    #[arg(long)]
    pub(super) odo: PathBuf,
    /// Where the IMU's x, y, z axes point: three letters of r/l, f/b, u/d (e.g. frd;
    /// default rfu for CSV, frd for KF-GINS, flu for MCAP).
    #[arg(long)]
    pub(super) imu_axes: Option<String>,
    /// IMU file layout: csv (with a header) or kf-gins (headerless text: time,
    /// Δθ xyz rad, Δv xyz m/s, forward-right-down).
    #[arg(long)]
    pub(super) imu_format: Option<String>,
    /// IMU topic of an MCAP log (sensor_msgs/msg/Imu; default: the only one).
    #[arg(long)]
    pub(super) imu_topic: Option<String>,
    /// Odometer topic of an MCAP log (nav_msgs/msg/Odometry or
    /// geometry_msgs/msg/TwistStamped; default: the only one).
    #[arg(long)]
    pub(super) odo_topic: Option<String>,
    /// Name of the time column in both files.
    #[arg(long)]
    pub(super) time_column: Option<String>,
    /// Name of the odometer speed column.
    #[arg(long)]
    pub(super) odo_speed_column: Option<String>,
    /// Odometer wheel-speed columns (comma-separated) whose mean is the speed, e.g.
    /// the rear wheels of a CAN log: `--wheels v_rl,v_rr`.
    #[arg(long, value_delimiter = ',')]
    pub(super) wheels: Vec<String>,
    /// Field separator: comma, semicolon, tab or whitespace.
    #[arg(long)]
    pub(super) delimiter: Option<String>,
    /// Longest IMU gap bridged (s); longer gaps are errors.
    #[arg(long, allow_negative_numbers = true)]
    pub(super) max_imu_gap_s: Option<f64>,
    /// Longest odometer dropout bridged (s); longer dropouts are errors.
    #[arg(long, allow_negative_numbers = true)]
    pub(super) max_odo_gap_s: Option<f64>,
    /// The odometer's latency (s): its timestamps are moved back by this much before
    /// it is resampled onto the IMU's epochs.
    #[arg(long, allow_negative_numbers = true)]
    pub(super) odo_delay_s: Option<f64>,
    /// Do not remove a significant odometer latency measured in the data (only
    /// report it: `input.odo_offset_estimated` and the `odometer_timing` check).
    /// By default it is removed, also after a declared `--odo-delay-s`
    /// (then the estimate is of what the declaration missed).
    #[arg(long)]
    pub(super) no_odo_offset_compensation: bool,
    /// Sensors TOML: `[location]`, `[noise]`, and for the files `[columns]`, `[units]`,
    /// `[input]` (see README). Flags override `[columns]` and `[input]`.
    #[arg(long)]
    pub(super) sensors: Option<PathBuf>,
}

#[derive(Args, Debug)]
#[command(args_override_self = true)]
pub(super) struct AlignArgs {
    #[command(flatten)]
    pub(super) input: InputArgs,
    /// Start from this initial heading (deg clockwise from north, e.g. a GNSS course)
    /// with pitch and roll levelled from the first seconds of data, instead of the
    /// self-contained coarse alignment (which needs a gyro that senses Earth rate).
    #[arg(long, allow_negative_numbers = true)]
    pub(super) initial_heading_deg: Option<f64>,
    /// 1σ of --initial-heading-deg (deg), finite and > 0.
    #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
    pub(super) initial_heading_sigma_deg: f64,
    /// GNSS fixes (CSV on the same --time-column): `lat_deg`, `lon_deg`, `alt_m` or
    /// `height_m`, optional `speed_mps` with `bearing_deg` (course over ground, deg
    /// clockwise from north) and per-row `speed_sigma_mps`, `bearing_sigma_deg`; σ
    /// otherwise from the sensors file's `[gnss]`. Velocity updates in the EKF; the
    /// location and (without --initial-heading-deg) the initial heading from it.
    #[arg(long)]
    pub(super) gnss: Option<PathBuf>,
    /// Write the JSON report here.
    #[arg(long)]
    pub(super) report: Option<PathBuf>,
    /// No table on stdout.
    #[arg(long)]
    pub(super) quiet: bool,
    /// Exit 0 even when the health is `degraded` or `failed`.
    #[arg(long)]
    pub(super) allow_degraded: bool,
    /// Also run a Rauch–Tung–Striebel smoother over the EKF's epochs; the report's
    /// `smoothed` gives the smoothed initial attitude, and `--history` the smoothed
    /// states and σ (`smoothed_…` columns, whole seconds).
    #[arg(long)]
    pub(super) smooth: bool,
    #[command(flatten)]
    pub(super) history: HistoryArgs,
    /// Write SVG figures of the run into this directory (created if missing).
    #[arg(long)]
    pub(super) plots: Option<PathBuf>,
}

#[derive(Args, Debug)]
#[command(args_override_self = true)]
pub(super) struct ObserveArgs {
    #[command(flatten)]
    pub(super) input: InputArgs,
    #[command(flatten)]
    pub(super) history: HistoryArgs,
    /// Write the JSON analysis here.
    #[arg(long)]
    pub(super) report: Option<PathBuf>,
    /// Print JSON instead of the table.
    #[arg(long)]
    pub(super) json: bool,
}

#[derive(Args, Debug)]
pub(super) struct ScenarioArgs {
    /// Print the default scenario TOML (the paper's Table 1 drive).
    #[arg(long)]
    pub(super) print_default: bool,
}

#[derive(Args, Debug)]
pub(super) struct MonteCarloArgs {
    /// Number of runs (seeds first_seed .. first_seed + runs); at least 10,
    /// below which the χ² interval of the mean NEES is not meaningful.
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u64).range(10..))]
    pub(super) runs: u64,
    /// Scenario TOML (default: the embedded paper_table1).
    #[arg(long)]
    pub(super) config: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(super) jobs: Option<usize>,
    /// First seed.
    #[arg(long, default_value_t = 1)]
    pub(super) first_seed: u64,
    /// Write the JSON summary here.
    #[arg(long)]
    pub(super) report: Option<PathBuf>,
    /// No progress bar and no table.
    #[arg(long)]
    pub(super) quiet: bool,
    /// What each run takes as the truth: `priors` (biases and lever arm drawn
    /// from the filter's priors per run) or `fixed` (the scenario's own values
    /// in every run, e.g. to isolate one error source with a scenario TOML).
    #[arg(long, value_enum, default_value_t = TruthsArg::Priors)]
    pub(super) truths: TruthsArg,
    /// Each run's start heading: `scenario` (the scenario's own, every run)
    /// or `drawn` (uniform on [0°, 360°) per run; the whole drive turns with
    /// it), which tests what depends on the direction of travel.
    #[arg(long, value_enum, default_value_t = HeadingArg::Scenario)]
    pub(super) heading: HeadingArg,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum HeadingArg {
    Scenario,
    Drawn,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum TruthsArg {
    Priors,
    Fixed,
}

impl InputArgs {
    /// The flags that override the sensors file's reading options.
    pub(super) fn flags(&self) -> InputFlags {
        InputFlags {
            imu_axes: self.imu_axes.clone(),
            imu_format: self.imu_format.clone(),
            imu_topic: self.imu_topic.clone(),
            odo_topic: self.odo_topic.clone(),
            time_column: self.time_column.clone(),
            odo_speed_column: self.odo_speed_column.clone(),
            wheels: self.wheels.clone(),
            delimiter: self.delimiter.clone(),
            max_imu_gap_s: self.max_imu_gap_s,
            max_odo_gap_s: self.max_odo_gap_s,
            odo_delay_s: self.odo_delay_s,
            no_odo_offset_compensation: self.no_odo_offset_compensation,
        }
    }

    /// The sensors file parsed and the reading options resolved.
    pub(super) fn prepare(&self) -> Result<inputs::Prepared, CliError> {
        let text = self
            .sensors
            .as_deref()
            .map(inputs::read_sensors_text)
            .transpose()?;
        let text = text.as_ref().map(|(t, n)| (t.as_str(), n.as_str()));
        Ok(inputs::prepare(text, &self.flags())?)
    }
}
