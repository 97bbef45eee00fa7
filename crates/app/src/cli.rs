//! The flags every lhd-guard program has.

use std::path::PathBuf;

/// Common flags; embed with `#[command(flatten)]`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct CommonArgs {
    /// Configuration file (TOML). Default: the program's file in the config folder
    /// (`$LHD_CONFIG_DIR`, else `./config`, else `config/` of the source tree the binary was built in).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,

    /// Override one configuration value, `SECTION.KEY=VALUE` as the keys of the configuration
    /// file (see its comments, and the examples below); repeatable. The value is read as TOML
    /// (number, boolean, string, array); a bare word is a string.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,

    /// LCM URL, e.g. `udpm://239.255.76.67:7667?ttl=0`. Default: `$LCM_DEFAULT_URL`, else the
    /// `lcm_url` of the configuration, else LCM's default. Checked before use: an unknown
    /// provider or option, or a value LCM cannot read, is an error.
    #[arg(long, value_name = "URL", value_parser = parse_lcm_url)]
    pub lcm_url: Option<String>,

    /// More log output (-v debug, -vv trace). `RUST_LOG` overrides.
    #[arg(short, long, action = clap::ArgAction::Count)]
    pub verbose: u8,
}

/// clap's value parser of `--lcm-url`: the URL, if [`lcm::url::check`] accepts it.
pub fn parse_lcm_url(s: &str) -> Result<String, String> {
    lcm::url::check(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.reason)
}

impl CommonArgs {
    /// Loads the configuration: `--config` or the default file named `default_file`, with the
    /// `--set` overrides applied.
    pub fn load_config<T: serde::de::DeserializeOwned>(
        &self,
        default_file: &str,
    ) -> anyhow::Result<(T, PathBuf)> {
        let path = match &self.config {
            Some(p) => p.clone(),
            None => crate::config::default_path(default_file)?,
        };
        let cfg = crate::config::load(&path, &self.set)?;
        tracing::info!("configuration: {}", path.display());
        Ok((cfg, path))
    }

    /// The LCM URL to use: `--lcm-url`, else `LCM_DEFAULT_URL`, else the configuration's.
    pub fn resolve_lcm_url(&self, from_config: Option<&str>) -> Option<String> {
        self.lcm_url
            .clone()
            .or_else(|| {
                std::env::var("LCM_DEFAULT_URL")
                    .ok()
                    .filter(|s| !s.is_empty())
            })
            .or_else(|| from_config.map(str::to_owned).filter(|s| !s.is_empty()))
    }
}
