//! `cargo xtask figures [--check]`: the data and plots behind the paper's Section 4
//! figures (Figs. 2–10), regenerated from the default scenario (`paper_table1`,
//! self-contained, seed 1) through the same pipeline as `odoins run`.
//!
//! Every file is produced in memory; without `--check` the files under `figures/`
//! are (re)written, with `--check` the command fails if any committed file differs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use plotters::style::RGBColor;

use odoins::pipeline;
use odoins::stack::attitude::frame::{B, N};
use odoins::stack::attitude::{Dcm, RAD_PER_ARCMIN};
use odoins::stack::filter::{HistoryRow, idx};
use odoins::stack::sim::{self as odoins_sim, Scenario, SimOutput};
use odoins::stack::strapdown as odoins_strapdown;

/// The seed of the reference figures.
pub const SEED: u64 = 1;
const DEG_PER_H: f64 = 180.0 / core::f64::consts::PI * 3600.0;
const UG: f64 = 1.0 / odoins::stack::attitude::units::MPS2_PER_UG;

use odoins::plot::{Axis, Figure, Panel, Series, colors, render_svg, zoomed_range};

const EST: RGBColor = colors::EST;
const TRUTH: RGBColor = colors::TRUTH;
const BOUND: RGBColor = colors::BOUND;
const AXES: [RGBColor; 3] = colors::AXES;

fn series(label: &str, color: RGBColor, dashed: bool, points: Vec<(f64, f64)>) -> Series {
    if dashed {
        Series::dashed(label, color, points)
    } else {
        Series::line(label, color, points)
    }
}

/// Renders stacked panels sharing the x axis into an SVG string (`odoins::plot`).
fn plot(
    title: &str,
    x_label: &str,
    panels: Vec<Panel>,
    columns: usize,
    aspect_equal: bool,
) -> Result<String> {
    render_svg(&Figure {
        title: title.to_owned(),
        x_label: x_label.to_owned(),
        panels,
        columns,
        equal_aspect: aspect_equal,
    })
    .map_err(|e| anyhow::anyhow!("{e}"))
}

fn linear(y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        y_label: y_label.to_owned(),
        axis: Axis::Linear(None),
        series,
    }
}

/// Nine significant digits: enough for any plot, robust to the last bit.
fn f(v: f64) -> String {
    format!("{v:.9e}")
}

fn csv(header: &str, rows: impl Iterator<Item = Vec<f64>>) -> String {
    let mut s = String::from(header);
    s.push('\n');
    for r in rows {
        let line: Vec<String> = r.into_iter().map(f).collect();
        s += &line.join(",");
        s.push('\n');
    }
    s
}

fn truth_at(sim: &SimOutput, t_s: f64) -> &odoins_sim::TruthSample {
    let k = (t_s * sim.rate_hz).round() as usize;
    &sim.truth[k.min(sim.truth.len() - 1)]
}

/// All generated files: (path relative to `figures/`, content).
pub fn generate() -> Result<Vec<(String, String)>> {
    let sc = Scenario::paper_table1();
    let (outcome, sim) =
        pipeline::run_scenario(&sc, SEED).context("running the default scenario")?;
    let hist: &[HistoryRow] = &outcome.align.history;
    let tp = &sim.truth_params;
    let mut files = Vec::new();

    // Fig. 2: trajectory, local east/north/up of P relative to the start (m).
    let p0 = sim.truth[0].pos;
    let rm = odoins_strapdown::earth::meridian_radius_m(p0.lat_rad) + p0.height_m;
    let rn = odoins_strapdown::earth::transverse_radius_m(p0.lat_rad) + p0.height_m;
    let enu = |p: &odoins_sim::Position| {
        [
            (p.lon_rad - p0.lon_rad) * rn * p0.lat_rad.cos(),
            (p.lat_rad - p0.lat_rad) * rm,
            p.height_m - p0.height_m,
        ]
    };
    let every_s = |step: usize| sim.truth.iter().step_by(step);
    let rate = sim.rate_hz.round() as usize;
    let traj: Vec<(f64, [f64; 3])> = every_s(rate).map(|t| (t.t_s, enu(&t.pos))).collect();
    files.push((
        "data/fig2_trajectory.csv".to_owned(),
        csv(
            "t_s,east_m,north_m,up_m",
            traj.iter().map(|(t, p)| vec![*t, p[0], p[1], p[2]]),
        ),
    ));
    files.push((
        "fig2_trajectory.svg".to_owned(),
        plot(
            "Fig. 2 — simulated trajectory (north vs east, m)",
            "east (m)",
            vec![linear(
                "north (m)",
                vec![series(
                    "IMU point P",
                    EST,
                    false,
                    traj.iter().map(|(_, p)| (p[0], p[1])).collect(),
                )],
            )],
            1,
            true,
        )?,
    ));

    // Fig. 3: velocity (ENU, m/s), 4 Hz.
    let vel: Vec<(f64, [f64; 3])> = every_s(rate / 4)
        .map(|t| (t.t_s, t.v_n.to_array()))
        .collect();
    files.push((
        "data/fig3_velocity.csv".to_owned(),
        csv(
            "t_s,v_e_mps,v_n_mps,v_u_mps",
            vel.iter().map(|(t, v)| vec![*t, v[0], v[1], v[2]]),
        ),
    ));
    let names = ["east", "north", "up"];
    files.push((
        "fig3_velocity.svg".to_owned(),
        plot(
            "Fig. 3 — simulated velocity",
            "t (s)",
            vec![linear(
                "velocity (m/s)",
                (0..3)
                    .map(|i| {
                        series(
                            names[i],
                            AXES[i],
                            false,
                            vel.iter().map(|(t, v)| (*t, v[i])).collect(),
                        )
                    })
                    .collect(),
            )],
            1,
            false,
        )?,
    ));

    // Fig. 4: gyro output in increment form (rad per 10 ms sample), every 25th sample.
    let gyro: Vec<(f64, [f64; 3])> = sim
        .imu
        .iter()
        .step_by(25)
        .map(|s| (s.t_s, s.dtheta_b.to_array()))
        .collect();
    files.push((
        "data/fig4_gyro_increments.csv".to_owned(),
        csv(
            "t_s,dtheta_x_rad,dtheta_y_rad,dtheta_z_rad",
            gyro.iter().map(|(t, g)| vec![*t, g[0], g[1], g[2]]),
        ),
    ));
    files.push((
        "fig4_gyro_increments.svg".to_owned(),
        plot(
            "Fig. 4 — gyro outputs (angle increments per sample)",
            "t (s)",
            (0..3)
                .map(|i| {
                    linear(
                        &format!("Δθ_{} (rad)", ["x", "y", "z"][i]),
                        vec![series(
                            "gyro",
                            AXES[i],
                            false,
                            gyro.iter().map(|(t, g)| (*t, g[i])).collect(),
                        )],
                    )
                })
                .collect::<Vec<_>>(),
            1,
            false,
        )?,
    ));

    // Figs. 5–10: estimate, truth, ±3σ from the EKF history (1 Hz).
    let t: Vec<f64> = hist.iter().map(|h| h.t_s).collect();
    // Each quantity twice: left, estimate and truth with the truth ± 3σ band on a
    // linear axis zoomed to where 3σ is within 10× its final value (the large
    // initial σ is clipped there, not allowed to flatten the convergence); right,
    // |error| and 3σ on a log axis over the whole drive.
    let est_panels = |label: &str, est: &[f64], truth: f64, sigma: &[f64]| -> [Panel; 2] {
        let tr = vec![truth; est.len()];
        let pts = |v: &mut dyn Iterator<Item = f64>| -> Vec<(f64, f64)> {
            t.iter().copied().zip(v).collect()
        };
        let lo = pts(&mut sigma.iter().map(|s| truth - 3.0 * s));
        let hi = pts(&mut sigma.iter().map(|s| truth + 3.0 * s));
        [
            Panel {
                y_label: label.to_owned(),
                axis: Axis::Linear(zoomed_range(&tr, sigma, Some(est))),
                series: vec![
                    Series::band("truth ± 3σ", BOUND, lo, hi),
                    Series::line("estimate", EST, pts(&mut est.iter().copied())),
                    Series::dashed("truth", TRUTH, pts(&mut tr.iter().copied())),
                ],
            },
            Panel {
                y_label: format!("|error| {label}"),
                axis: Axis::Log,
                series: vec![
                    Series::dashed("3σ", BOUND, pts(&mut sigma.iter().map(|s| 3.0 * s))),
                    Series::line(
                        "|estimate − truth|",
                        EST,
                        pts(&mut est.iter().map(|e| (e - truth).abs())),
                    ),
                ],
            },
        ]
    };
    let col = |g: &dyn Fn(&HistoryRow) -> f64| hist.iter().map(g).collect::<Vec<f64>>();
    let mut est_fig = |stem: &str,
                       title: &str,
                       header: &str,
                       panels: Vec<(String, Vec<f64>, f64, Vec<f64>)>|
     -> Result<()> {
        let rows = (0..t.len()).map(|i| {
            let mut r = vec![t[i]];
            for (_, e, tr, s) in &panels {
                r.extend([e[i], *tr, s[i]]);
            }
            r
        });
        files.push((format!("data/{stem}.csv"), csv(header, rows)));
        let ps: Vec<Panel> = panels
            .iter()
            .flat_map(|(l, e, tr, s)| est_panels(l, e, *tr, s))
            .collect();
        files.push((format!("{stem}.svg"), plot(title, "t (s)", ps, 2, false)?));
        Ok(())
    };

    est_fig(
        "fig5_scale_factor",
        "Fig. 5 — odometer scale factor k",
        "t_s,k,k_truth,k_sigma",
        vec![(
            "k".into(),
            col(&|h| h.k),
            tp.odometer_k,
            col(&|h| h.sigma[idx::K]),
        )],
    )?;
    est_fig(
        "fig6_mounting_angles",
        "Fig. 6 — mounting angles αx, αz (′)",
        "t_s,alpha_x_arcmin,alpha_x_truth_arcmin,alpha_x_sigma_arcmin,alpha_z_arcmin,alpha_z_truth_arcmin,alpha_z_sigma_arcmin",
        vec![
            (
                "αx (′)".into(),
                col(&|h| h.alpha_x_rad / RAD_PER_ARCMIN),
                tp.mounting.alpha_x_rad / RAD_PER_ARCMIN,
                col(&|h| h.sigma[idx::AX] / RAD_PER_ARCMIN),
            ),
            (
                "αz (′)".into(),
                col(&|h| h.alpha_z_rad / RAD_PER_ARCMIN),
                tp.mounting.alpha_z_rad / RAD_PER_ARCMIN,
                col(&|h| h.sigma[idx::AZ] / RAD_PER_ARCMIN),
            ),
        ],
    )?;
    let xyz = ["x", "y", "z"];
    let vec3 = |name: &str,
                unit: &str,
                pick: fn(&HistoryRow) -> [f64; 3],
                truth: [f64; 3],
                start: usize,
                scale: f64| {
        (0..3)
            .map(|i| {
                (
                    format!("{name}_{} ({unit})", xyz[i]),
                    hist.iter()
                        .map(|h| pick(h)[i] * scale)
                        .collect::<Vec<f64>>(),
                    truth[i] * scale,
                    hist.iter()
                        .map(|h| h.sigma[start + i] * scale)
                        .collect::<Vec<f64>>(),
                )
            })
            .collect::<Vec<_>>()
    };
    let header3 = |stem: &str, unit: &str| {
        let mut h = String::from("t_s");
        for a in xyz {
            let _ = write!(
                h,
                ",{stem}_{a}_{unit},{stem}_{a}_truth_{unit},{stem}_{a}_sigma_{unit}"
            );
        }
        h
    };
    est_fig(
        "fig7_lever_arm",
        "Fig. 7 — lever arm l^b (m)",
        &header3("lever", "m"),
        vec3(
            "l",
            "m",
            |h| h.lever_arm_b_m,
            tp.lever_arm_b_m.to_array(),
            idx::LEVER.start,
            1.0,
        ),
    )?;

    // Fig. 8: attitude error φ (estimate vs truth, ENU, ′) — its truth is 0 — with ±3σ.
    let phi: Vec<[f64; 3]> = hist
        .iter()
        .map(|h| {
            let c_est: Dcm<B, N> = h.attitude.to_dcm();
            let c_true = truth_at(&sim, h.t_s).c_b_n;
            Dcm::attitude_error_phi(&c_est, &c_true)
                .to_array()
                .map(|v| v / RAD_PER_ARCMIN)
        })
        .collect();
    let enu_names = ["φ_E", "φ_N", "φ_U"];
    est_fig(
        "fig8_attitude_error",
        "Fig. 8 — attitude error φ of the estimate (′)",
        "t_s,phi_e_arcmin,phi_e_truth_arcmin,phi_e_sigma_arcmin,phi_n_arcmin,phi_n_truth_arcmin,phi_n_sigma_arcmin,phi_u_arcmin,phi_u_truth_arcmin,phi_u_sigma_arcmin",
        (0..3)
            .map(|i| {
                (
                    format!("{} (′)", enu_names[i]),
                    phi.iter().map(|p| p[i]).collect(),
                    0.0,
                    hist.iter()
                        .map(|h| h.sigma[idx::ATT.start + i] / RAD_PER_ARCMIN)
                        .collect(),
                )
            })
            .collect(),
    )?;
    est_fig(
        "fig9_accel_bias",
        "Fig. 9 — accelerometer bias (µg)",
        &header3("ba", "ug"),
        vec3(
            "b_a",
            "µg",
            |h| h.accel_bias_b_mps2,
            tp.accel_bias_b_mps2.to_array(),
            idx::BA.start,
            UG,
        ),
    )?;
    est_fig(
        "fig10_gyro_drift",
        "Fig. 10 — gyro drift (°/h)",
        &header3("bg", "deg_per_h"),
        vec3(
            "b_g",
            "°/h",
            |h| h.gyro_bias_b_radps,
            tp.gyro_bias_b_radps.to_array(),
            idx::BG.start,
            DEG_PER_H,
        ),
    )?;

    // Headline numbers beside the paper's, as CSV and as the Markdown table that
    // figures/README.md links (generated, so it cannot go stale).
    let r = &outcome.report;
    let e = r.errors.as_ref().context("run reports carry errors")?;
    let est = &r.estimates;
    let mut h = String::from("quantity,estimate,sigma,error,paper_accuracy\n");
    let mut md = String::from(
        "| quantity | estimate | 1σ | error | paper's accuracy | \\|error\\| within it? |\n| --- | --- | --- | --- | --- | --- |\n",
    );
    let mut row = |q: &str, v: f64, s: Option<f64>, err: f64, paper: f64, unit: &str| {
        let _ = writeln!(
            h,
            "{q},{},{},{},{}",
            f(v),
            s.map_or_else(String::new, f),
            f(err),
            f(paper)
        );
        let _ = writeln!(
            md,
            "| {q} | {v:.6} | {} | {err:+.3e} | {paper} {unit} | {} |",
            s.map_or_else(|| "—".to_owned(), |s| format!("{s:.2e}")),
            if err.abs() <= paper { "yes" } else { "**no**" }
        );
    };
    row(
        "k",
        est.odometer_scale_k,
        est.sigma_odometer_scale_k,
        e.odometer_scale_k,
        1e-4,
        "(0.01 %)",
    );
    let m = &est.mounting_arcmin;
    row(
        "alpha_x (′)",
        m.alpha_x,
        m.sigma_alpha_x,
        e.mounting_arcmin.alpha_x,
        1.0,
        "′",
    );
    row(
        "alpha_z (′)",
        m.alpha_z,
        m.sigma_alpha_z,
        e.mounting_arcmin.alpha_z,
        1.0,
        "′",
    );
    for (i, a) in xyz.iter().enumerate() {
        let s = [
            est.lever_arm_m.sigma_x,
            est.lever_arm_m.sigma_y,
            est.lever_arm_m.sigma_z,
        ][i];
        row(
            &format!("lever_{a} (m)"),
            est.lever_arm_m.to_array()[i],
            s,
            e.lever_arm_m.to_array()[i],
            0.1,
            "m",
        );
    }
    let a = &est.attitude_deg;
    row(
        "pitch (′)",
        a.pitch * 60.0,
        a.sigma_pitch.map(|s| s * 60.0),
        e.attitude_deg.pitch * 60.0,
        0.1,
        "′",
    );
    row(
        "roll (′)",
        a.roll * 60.0,
        a.sigma_roll.map(|s| s * 60.0),
        e.attitude_deg.roll * 60.0,
        0.1,
        "′",
    );
    row(
        "heading (′)",
        a.heading * 60.0,
        a.sigma_heading.map(|s| s * 60.0),
        e.attitude_deg.heading * 60.0,
        0.5,
        "′",
    );
    files.push(("data/headline.csv".to_owned(), h));
    files.push(("data/headline.md".to_owned(), md));

    // The figures `odoins run --plots DIR` draws for the same run: the history
    // table the CLI writes, drawn by the same module.
    let table = odoins::history::HistoryTable::from_rows(hist, &r.segments, Some(&sim));
    for (stem, fig) in odoins::plot::figures(&table).map_err(|e| anyhow::anyhow!("{e}"))? {
        files.push((
            format!("run/{stem}.svg"),
            render_svg(&fig).map_err(|e| anyhow::anyhow!("{e}"))?,
        ));
    }
    Ok(files)
}

/// Writes the files, or with `check` fails if any committed one is stale.
pub fn run(root: &Path, check: bool) -> Result<()> {
    let dir: PathBuf = root.join("figures");
    let files = generate()?;
    let mut stale = Vec::new();
    for (rel, content) in &files {
        let path = dir.join(rel);
        if check {
            match std::fs::read_to_string(&path) {
                Ok(old) if old == *content => {}
                _ => stale.push(rel.clone()),
            }
        } else {
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent)
                    .with_context(|| format!("creating {}", parent.display()))?;
            }
            std::fs::write(&path, content)
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    if check {
        if !stale.is_empty() {
            bail!(
                "figures are stale (regenerate with `cargo xtask figures` and commit): {}",
                stale.join(", ")
            );
        }
        println!("figures: {} files up to date", files.len());
    } else {
        println!(
            "figures: wrote {} files under {}",
            files.len(),
            dir.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn check_passes_on_fresh_files_and_fails_on_a_changed_one() {
        let root =
            std::env::temp_dir().join(format!("odoins-xtask-figures-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        super::run(&root, false).expect("generate");
        super::run(&root, true).expect("fresh files pass --check");
        let p = root.join("figures/data/headline.csv");
        let text = std::fs::read_to_string(&p).expect("written") + "tampered\n";
        std::fs::write(&p, text).expect("write");
        let err = super::run(&root, true).expect_err("a changed file fails --check");
        assert!(err.to_string().contains("data/headline.csv"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
