//! `rlshap train`: DDPG training with progress bar, periodic evaluation, learning curve (CSV
//! and PNG), checkpoints and `--resume`.

use crate::error::input;
use crate::io::{read, write_atomic};
use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rlshap_ddpg::{curve_csv, Config, CurvePoint, Event, Trainer};
use rlshap_plot::{render_learning_curve, LearningPoint};
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Training configuration (TOML; unknown keys are errors). Defaults are the paper's
    /// hyperparameters, see configs/ddpg.toml. Not needed with --resume.
    #[arg(long, value_name = "FILE.toml", required_unless_present = "resume")]
    pub config: Option<PathBuf>,
    /// Model file to write (safetensors): the exported actor, its normalization, a
    /// background set and metadata. Rewritten at every new best evaluation and at the end.
    #[arg(long, value_name = "models/NAME.safetensors")]
    pub out: PathBuf,
    /// Continue the run stored in this checkpoint (same configuration and seed).
    #[arg(long, value_name = "CKPT")]
    pub resume: Option<PathBuf>,
    /// Seed of all randomness (networks, noise, minibatches, training tracks).
    #[arg(long, default_value_t = 0, conflicts_with = "resume")]
    pub seed: u64,
    /// Total environment steps (overrides train.total_steps).
    #[arg(long, value_name = "N")]
    pub steps: Option<u64>,
    /// Folder for the checkpoint, learning curve CSV/PNG [default: runs/NAME].
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// No progress bar (log lines only).
    #[arg(long)]
    pub no_progress: bool,
}

pub fn run(a: TrainArgs) -> Result<()> {
    let name = a
        .out
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .filter(|s| !s.is_empty())
        .ok_or_else(|| input(format!("{}: not a file name", a.out.display())))?;
    let run_dir = a
        .run_dir
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&name));
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    if let Some(parent) = a.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let ckpt = run_dir.join("checkpoint.safetensors");

    let mut trainer = match &a.resume {
        Some(path) => {
            let t = Trainer::load_checkpoint(path).map_err(input)?;
            if let Some(cfg_path) = &a.config {
                let cfg = parse_config(cfg_path)?;
                let mut stored = t.cfg.clone();
                stored.train.total_steps = cfg.train.total_steps;
                if stored != cfg {
                    return Err(input(format!(
                        "{}: differs from the configuration stored in {} (a resumed run keeps its configuration; only --steps may change)",
                        cfg_path.display(),
                        path.display()
                    )));
                }
            }
            tracing::info!(step = t.step, "resumed from {}", path.display());
            t
        }
        None => {
            let path = a
                .config
                .as_ref()
                .ok_or_else(|| input("--config is required"))?;
            Trainer::new(parse_config(path)?, a.seed)
        }
    };
    if let Some(n) = a.steps {
        trainer.cfg.train.total_steps = n;
    }
    let total = trainer.cfg.train.total_steps;
    if trainer.step >= total {
        return Err(input(format!(
            "the run is already at step {} >= {total} total steps (raise --steps)",
            trainer.step
        )));
    }
    tracing::info!(
        seed = trainer.seed,
        total,
        "training; config:\n{}",
        trainer.cfg.to_toml()
    );

    let pb = if a.no_progress {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(total)
    };
    pb.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps {per_sec} eta {eta} | {msg}",
        )
        .map_err(|e| anyhow::anyhow!("progress template: {e}"))?
        .progress_chars("=> "),
    );
    pb.set_position(trainer.step);
    pb.set_message(trainer.curve.last().map_or("eval: -".to_string(), |p| {
        format!("eval {:.1}", p.eval_mean_return)
    }));

    let start = Instant::now();
    let elapsed0 = trainer.elapsed_s;
    let step0 = trainer.step;
    let csv_path = run_dir.join("curve.csv");
    let png_path = run_dir.join("curve.png");
    let out = a.out.clone();
    let mut on_event = |t: &mut Trainer, ev: Event<'_>| -> Result<(), rlshap_ddpg::HookError> {
        t.elapsed_s = elapsed0 + start.elapsed().as_secs_f64();
        match ev {
            Event::Progress { step } => pb.set_position(step),
            Event::Eval { point, best } => {
                let line = format!(
                    "step {} eval {:.2} (finished {:.0}%, over limit {:.2}%, {:.3} kWh/km) train {} closs {:.4} aloss {:.3}{}",
                    point.step,
                    point.eval_mean_return,
                    100.0 * point.eval_finished_share,
                    100.0 * point.eval_mean_over_limit_share,
                    point.eval_mean_energy_kwh_per_km,
                    point
                        .train_return_mean
                        .map_or("-".to_string(), |r| format!("{r:.1}")),
                    point.critic_loss,
                    point.actor_loss,
                    if best { " *best*" } else { "" }
                );
                tracing::info!("{line}");
                if a.no_progress {
                    eprintln!("{line}");
                }
                pb.set_message(format!(
                    "eval {:.1} best {:.1}",
                    point.eval_mean_return,
                    t.best.as_ref().map_or(f64::NAN, |b| b.eval_mean_return)
                ));
                write_curve(&t.curve, &csv_path, &png_path)
                    .map_err(|e| rlshap_node::logging::error_line(&e))?;
                if best || t.step == t.cfg.train.total_steps {
                    export(t, &name, &out).map_err(|e| rlshap_node::logging::error_line(&e))?;
                }
            }
            Event::Checkpoint { path, step } => {
                tracing::info!(step, "checkpoint {}", path.display());
            }
        }
        Ok(())
    };
    let result = trainer.train(total, Some(&ckpt), &mut on_event);
    pb.finish_and_clear();
    result.with_context(|| {
        format!(
            "training stopped; last good checkpoint: {} (resume with --resume)",
            ckpt.display()
        )
    })?;
    trainer.elapsed_s = elapsed0 + start.elapsed().as_secs_f64();
    export(&trainer, &name, &a.out)?;
    let best = trainer.best.as_ref();
    eprintln!(
        "done: {} steps in {:.0} s ({:.0} steps/s this session); best eval {:.2} at step {}; model {}; checkpoint {}",
        trainer.step,
        trainer.elapsed_s,
        (trainer.step - step0) as f64 / start.elapsed().as_secs_f64().max(1e-9),
        best.map_or(f64::NAN, |b| b.eval_mean_return),
        best.map_or(0, |b| b.step),
        a.out.display(),
        ckpt.display()
    );
    Ok(())
}

fn parse_config(path: &Path) -> Result<Config> {
    let text = read(path)?;
    Config::from_toml(&text).map_err(|e| input(format!("{}: {e}", path.display())))
}

fn export(t: &Trainer, name: &str, out: &Path) -> Result<()> {
    let m = t.export_model(name);
    m.save(out)?;
    tracing::info!(
        id = m.model_id(),
        eval = m.metadata.get("eval_mean_return").map(String::as_str),
        "model written to {}",
        out.display()
    );
    Ok(())
}

fn write_curve(curve: &[CurvePoint], csv: &Path, png: &Path) -> Result<()> {
    write_atomic(csv, curve_csv(curve).as_bytes())?;
    let points: Vec<LearningPoint> = curve
        .iter()
        .map(|p| LearningPoint {
            step: p.step,
            eval_mean_return: p.eval_mean_return,
            train_return_mean: p.train_return_mean,
        })
        .collect();
    if let Some(fig) =
        render_learning_curve(&points).with_context(|| format!("plotting {}", png.display()))?
    {
        fig.save(png)?;
    }
    Ok(())
}
