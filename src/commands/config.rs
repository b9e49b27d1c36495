//! `memsweep config show|list`: the built-in presets (`config::PRESETS`), printed with their
//! comments as a start for a config of one's own.

use super::CommandError;
use crate::config::{preset, PRESETS};
use crate::error::InputError;

/// Arguments of `memsweep config`.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigArgs {
    /// `show NAME` or `list`.
    #[command(subcommand)]
    pub action: ConfigAction,
}

/// What `memsweep config` does.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ConfigAction {
    /// Print a preset with its comments (paper, small): a start for a config of your own.
    Show {
        /// paper or small.
        name: String,
    },
    /// List the presets.
    List,
}

/// `memsweep config show NAME` prints the preset's text; `memsweep config list` one line per
/// preset (name, file, the first comment line's description).
pub fn cli(args: &ConfigArgs) -> Result<(), CommandError> {
    match &args.action {
        ConfigAction::Show { name } => match preset(name) {
            Some((_, text)) => {
                print!("{text}");
                Ok(())
            }
            None => Err(InputError::new(
                "command line",
                "NAME",
                format!(
                    "is not a preset (got '{name}'); the presets are: {}",
                    PRESETS
                        .iter()
                        .map(|(n, _, _)| *n)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            )
            .into()),
        },
        ConfigAction::List => {
            for (n, f, t) in PRESETS {
                // The first comment line: "# configs/x.toml — what it is".
                let first = t.lines().next().unwrap_or("");
                let what = first.split_once(" — ").map_or(first, |(_, w)| w);
                println!("{n:<6} ({f}) {what}");
            }
            Ok(())
        }
    }
}
