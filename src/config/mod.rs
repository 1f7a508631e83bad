//! Settings: compiled-in defaults (`default.toml`, which doubles as the reference)
//! < an optional TOML file < `CPMEM_*` environment variables < command-line flags.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use secrecy::SecretString;
use serde::Deserialize;

use crate::domain::recipe;

const DEFAULTS: &str = include_str!("default.toml");

/// Environment variables and the setting each one sets (dotted for nested tables).
pub const ENV_VARS: &[(&str, &str)] = &[
    ("CPMEM_BIND", "bind"),
    ("CPMEM_DATA_DIR", "data_dir"),
    ("CPMEM_STORE", "store"),
    ("CPMEM_ADMIN_KEY", "admin_key"),
    ("CPMEM_LOG", "log"),
    ("CPMEM_LOG_FORMAT", "log_format"),
    ("CPMEM_MODEL_DIR", "model_dir"),
    ("CPMEM_REQUEST_TIMEOUT_SECS", "request_timeout_secs"),
    ("CPMEM_STUDY_DATA", "study_data"),
    ("CPMEM_REPLICA_ID", "replica_id"),
    ("CPMEM_AUTH_RECHECK_SECS", "auth.recheck_secs"),
    ("CPMEM_AUTH_OUTAGE_GRACE_SECS", "auth.outage_grace_secs"),
    ("CPMEM_LIMITS_ROBOT_RATE", "limits.robot_rate"),
    ("CPMEM_LIMITS_ROBOT_BURST", "limits.robot_burst"),
    ("CPMEM_LIMITS_KEY_RATE", "limits.key_rate"),
    ("CPMEM_LIMITS_KEY_BURST", "limits.key_burst"),
    (
        "CPMEM_LIMITS_AUTH_FAILURES_PER_MIN",
        "limits.auth_failures_per_min",
    ),
    (
        "CPMEM_LIMITS_HEADER_TIMEOUT_SECS",
        "limits.header_timeout_secs",
    ),
    ("CPMEM_CORS_ORIGINS", "cors.allowed_origins"),
    ("CPMEM_METRICS_ACCESS", "metrics.access"),
    ("CPMEM_JANUSGRAPH_URL", "janusgraph.url"),
    ("CPMEM_JANUSGRAPH_POOL", "janusgraph.pool_size"),
    ("CPMEM_JANUSGRAPH_NAMESPACE", "janusgraph.namespace"),
    ("CPMEM_CPS_ROBOT_WRITES", "cps.robot_writes"),
    ("CPMEM_TRAINING_ACTIVATION", "training.activation"),
    ("CPMEM_TRAINING_WHEN_BUSY", "training.when_busy"),
    ("CPMEM_TRAINING_ENCODER", "training.encoder"),
    ("CPMEM_TRAINING_EPOCHS", "training.epochs"),
    ("CPMEM_TRAINING_RUNS", "training.runs"),
    ("CPMEM_TRAINING_LEASE_SECS", "training.lease_secs"),
    ("CPMEM_TRAINING_PRELOAD_ENCODER", "training.preload_encoder"),
    ("CPMEM_TRAINING_CRON", "training.schedule.cron"),
    (
        "CPMEM_TRAINING_INTERVAL_SECS",
        "training.schedule.interval_secs",
    ),
    (
        "CPMEM_TRAINING_MIN_NEW_CPS",
        "training.schedule.min_new_cps",
    ),
];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StoreKind {
    Embedded,
    Janusgraph,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogFormat {
    Text,
    Json,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JanusGraphSettings {
    pub url: String,
    pub pool_size: u32,
    /// Isolates this service's data from others on the same server (tests use one each).
    pub namespace: String,
}

/// What a CP a robot stores is until an operator looks at it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotWrites {
    /// Active at once, for everyone.
    Active,
    /// Pending: in its own team's memory only, until an operator enables it.
    Pending,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CpSettings {
    pub robot_writes: RobotWrites,
}

/// How long a verified API key is trusted without the store (see [`crate::auth::Authenticator`]).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuthSettings {
    /// Seconds a verified key is used without asking the store again; also the longest a
    /// key revoked on another replica keeps working here while the store answers.
    pub recheck_secs: u64,
    /// While the store is unreachable, a key verified within this many seconds keeps
    /// working; 0: every request that needs a re-check fails with 503 during an outage.
    pub outage_grace_secs: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActivationPolicy {
    Approval,
    Auto,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WhenBusy {
    Queue,
    Reject,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleSettings {
    pub cron: String,
    pub interval_secs: u64,
    pub min_new_cps: u64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingSettings {
    pub activation: ActivationPolicy,
    pub when_busy: WhenBusy,
    #[serde(default = "recipe_epochs")]
    pub epochs: u32,
    #[serde(default = "recipe_seed")]
    pub seed: u64,
    #[serde(default = "recipe_k")]
    pub k: u32,
    #[serde(default = "recipe_runs")]
    pub runs: u32,
    pub encoder: crate::domain::Encoder,
    /// Whether the training thread loads `encoder` at start, before any run asks for it.
    pub preload_encoder: bool,
    /// Seconds the replica executing a run holds the training lease without renewing it.
    pub lease_secs: u64,
    pub schedule: ScheduleSettings,
}

// Unset in default.toml: the recipe's own values (domain::recipe) apply.
fn recipe_epochs() -> u32 {
    recipe::EPOCHS
}
fn recipe_seed() -> u64 {
    recipe::SEED
}
fn recipe_k() -> u32 {
    recipe::K
}
fn recipe_runs() -> u32 {
    recipe::RUNS
}

/// Budgets per client. A rate of 0 turns that limit off.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitSettings {
    /// Requests per second a robot key may make, sustained.
    pub robot_rate: u32,
    /// Requests a robot key may make at once before the rate applies.
    pub robot_burst: u32,
    /// The same for operator and admin keys.
    pub key_rate: u32,
    pub key_burst: u32,
    /// Wrong keys one client address may send per minute before it is answered 429.
    pub auth_failures_per_min: u32,
    /// Seconds a connection may take to send a request head, counted from its opening or
    /// from its previous response (so it also closes idle keep-alive connections).
    pub header_timeout_secs: u64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CorsSettings {
    /// Origins browsers may call the API from; empty turns CORS off.
    #[serde(deserialize_with = "list_or_commas")]
    pub allowed_origins: Vec<String>,
    /// How long a browser may keep a preflight's answer.
    pub max_age_secs: u64,
}

/// Who may read `GET /metrics`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricsAccess {
    /// Anyone connecting from a loopback address; others need a key.
    Loopback,
    /// Any valid API key.
    Key,
    /// Anyone.
    Open,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetricsSettings {
    pub access: MetricsAccess,
}

/// A list from a TOML array, or from one comma-separated string (environment variables).
fn list_or_commas<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Raw {
        List(Vec<String>),
        Commas(String),
    }
    let list = match Raw::deserialize(d)? {
        Raw::List(list) => list,
        Raw::Commas(s) => s.split(',').map(str::to_owned).collect(),
    };
    Ok(list
        .into_iter()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .collect())
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Settings {
    pub bind: SocketAddr,
    pub data_dir: PathBuf,
    pub store: StoreKind,
    pub log: String,
    pub log_format: LogFormat,
    pub model_dir: PathBuf,
    pub request_timeout_secs: u64,
    /// `SecretString` keeps the key out of `Debug` output and logs.
    #[serde(default)]
    pub admin_key: Option<SecretString>,
    /// The co-learning study's data folder (`raw-data.json`, `data_aggregate_complete.csv`).
    pub study_data: PathBuf,
    /// This process's name among replicas; empty: the host name and a random suffix.
    pub replica_id: String,
    pub auth: AuthSettings,
    pub janusgraph: JanusGraphSettings,
    pub cps: CpSettings,
    pub training: TrainingSettings,
    pub limits: LimitSettings,
    pub cors: CorsSettings,
    pub metrics: MetricsSettings,
}

/// The host name and a random suffix: unique among live processes without configuration,
/// and new at each start (a restarted replica does not inherit its old leases).
fn generated_replica_id() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "cpmem".into());
    format!("{host}-{:08x}", rand::random::<u32>())
}

/// The study's CP export, in [`Settings::study_data`].
pub const STUDY_CPS: &str = "raw-data.json";
/// The study's round outcomes, in [`Settings::study_data`].
pub const STUDY_ROUNDS: &str = "data_aggregate_complete.csv";

/// A study file that is not where `study_data` says.
#[derive(Debug, thiserror::Error)]
#[error(
    "the co-learning study data is not at {}: {} is missing. It is the co-learning study's CP \
     export (raw-data.json) and round outcomes (data_aggregate_complete.csv), published with \
     the paper's code (see the README, \"Study data\"); set CPMEM_STUDY_DATA (or study_data \
     in the config file) to the folder that holds them",
    .dir.display(),
    .file
)]
pub struct StudyDataMissing {
    pub dir: PathBuf,
    pub file: &'static str,
}

/// The study data folder as the tests, benchmarks and scripts see it: `CPMEM_STUDY_DATA`,
/// else the compiled-in default (relative to the working directory).
pub fn study_data_dir() -> PathBuf {
    match std::env::var_os("CPMEM_STUDY_DATA") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => {
            let defaults: toml::Table = DEFAULTS
                .parse()
                .expect("compiled-in defaults are valid TOML");
            PathBuf::from(
                defaults["study_data"]
                    .as_str()
                    .expect("study_data is a string"),
            )
        }
    }
}

/// `file` (e.g. [`STUDY_CPS`]) in the study data folder `dir`, if it is there.
pub fn study_file(dir: &Path, file: &'static str) -> Result<PathBuf, StudyDataMissing> {
    let path = dir.join(file);
    if path.is_file() {
        Ok(path)
    } else {
        Err(StudyDataMissing {
            dir: dir.to_owned(),
            file,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("config file {path} is not valid TOML: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

impl Settings {
    /// Loads the layers; `overrides` are flag values as (setting, value) pairs.
    pub fn load(file: Option<&Path>, overrides: &[(&str, String)]) -> Result<Self, ConfigError> {
        let env: Vec<(&str, String)> = ENV_VARS
            .iter()
            .filter_map(|(var, key)| std::env::var(var).ok().map(|v| (*key, v)))
            .collect();
        Self::from_layers(file, &env, overrides)
    }

    /// Like [`Settings::load`] with the environment given explicitly (for tests).
    pub fn from_layers(
        file: Option<&Path>,
        env: &[(&str, String)],
        overrides: &[(&str, String)],
    ) -> Result<Self, ConfigError> {
        let mut table: toml::Table = DEFAULTS
            .parse()
            .expect("compiled-in defaults are valid TOML");
        if let Some(path) = file {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.to_owned(),
                source,
            })?;
            let file_table: toml::Table =
                text.parse()
                    .map_err(|e: toml::de::Error| ConfigError::Parse {
                        path: path.to_owned(),
                        message: e.message().to_owned(),
                    })?;
            merge(&mut table, file_table);
        }
        for (key, value) in env.iter().chain(overrides) {
            set_dotted(&mut table, key, scalar(value));
        }
        let mut settings: Settings = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Invalid(e.message().to_owned()))?;
        settings.validate()?;
        if settings.replica_id.is_empty() {
            settings.replica_id = generated_replica_id();
        }
        Ok(settings)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let id = &self.replica_id;
        if id.len() > 100 || id.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(ConfigError::Invalid(
                "replica_id must be at most 100 characters without spaces".into(),
            ));
        }
        if self.request_timeout_secs == 0 {
            return Err(ConfigError::Invalid(
                "request_timeout_secs must be at least 1".into(),
            ));
        }
        if self.training.lease_secs < 3 {
            return Err(ConfigError::Invalid(
                "training.lease_secs must be at least 3 (it is renewed every third of it)".into(),
            ));
        }
        if self.auth.recheck_secs == 0 {
            return Err(ConfigError::Invalid(
                "auth.recheck_secs must be at least 1".into(),
            ));
        }
        if self.limits.header_timeout_secs == 0 {
            return Err(ConfigError::Invalid(
                "limits.header_timeout_secs must be at least 1".into(),
            ));
        }
        for origin in &self.cors.allowed_origins {
            let valid = (origin.starts_with("http://") || origin.starts_with("https://"))
                && axum::http::HeaderValue::from_str(origin).is_ok();
            if !valid && origin != "*" {
                return Err(ConfigError::Invalid(format!(
                    "cors.allowed_origins: {origin:?} is not an origin such as https://console.example.org"
                )));
            }
        }
        if self.janusgraph.pool_size == 0 {
            return Err(ConfigError::Invalid(
                "janusgraph.pool_size must be at least 1".into(),
            ));
        }
        if !(self.janusgraph.url.starts_with("ws://") || self.janusgraph.url.starts_with("wss://"))
        {
            return Err(ConfigError::Invalid(format!(
                "janusgraph.url must be a ws:// or wss:// URL (got {:?})",
                self.janusgraph.url
            )));
        }
        let training = &self.training;
        if training.epochs == 0 || training.k < 2 || training.runs == 0 {
            return Err(ConfigError::Invalid(
                "training: epochs and runs must be at least 1, k at least 2".into(),
            ));
        }
        let schedule = &self.training.schedule;
        if !schedule.cron.trim().is_empty() {
            if schedule.interval_secs > 0 {
                return Err(ConfigError::Invalid(
                    "training.schedule: set cron or interval_secs, not both".into(),
                ));
            }
            croner::Cron::new(&schedule.cron)
                .with_seconds_required()
                .parse()
                .map_err(|e| {
                    ConfigError::Invalid(format!(
                        "training.schedule.cron {:?} is not a 6-field cron expression: {e}",
                        schedule.cron
                    ))
                })?;
        }
        Ok(())
    }
}

/// Environment and flag values are strings; numbers and booleans are read as such.
fn scalar(raw: &str) -> toml::Value {
    if let Ok(n) = raw.parse::<i64>() {
        return toml::Value::Integer(n);
    }
    match raw {
        "true" => toml::Value::Boolean(true),
        "false" => toml::Value::Boolean(false),
        _ => toml::Value::String(raw.to_owned()),
    }
}

fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) {
    match key.split_once('.') {
        None => {
            table.insert(key.to_owned(), value);
        }
        Some((head, rest)) => {
            let entry = table
                .entry(head.to_owned())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let toml::Value::Table(inner) = entry {
                set_dotted(inner, rest, value);
            }
        }
    }
}

fn merge(base: &mut toml::Table, overlay: toml::Table) {
    for (key, value) in overlay {
        match (base.get_mut(&key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(over)) => merge(inner, over),
            (_, value) => {
                base.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use secrecy::ExposeSecret;

    #[test]
    fn defaults_load() {
        let s = Settings::from_layers(None, &[], &[]).unwrap();
        assert_eq!(s.bind.to_string(), "127.0.0.1:8080");
        assert_eq!(s.store, StoreKind::Embedded);
        assert!(s.admin_key.is_none());
    }

    #[test]
    fn layers_override_in_order() {
        let dir = std::env::temp_dir().join(format!("cpmem-config-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("c.toml");
        std::fs::write(
            &file,
            "bind = \"0.0.0.0:1\"\ndata_dir = \"/from/file\"\n[janusgraph]\npool_size = 3\n",
        )
        .unwrap();
        let env = [
            ("data_dir", "/from/env".to_string()),
            ("admin_key", "cpmem_secret".to_string()),
        ];
        let flags = [("bind", "127.0.0.1:9".to_string())];
        let s = Settings::from_layers(Some(&file), &env, &flags).unwrap();
        assert_eq!(s.bind.to_string(), "127.0.0.1:9");
        assert_eq!(s.data_dir, PathBuf::from("/from/env"));
        assert_eq!(s.janusgraph.pool_size, 3);
        assert_eq!(s.janusgraph.url, "ws://127.0.0.1:8182/gremlin");
        assert_eq!(
            s.admin_key.as_ref().unwrap().expose_secret(),
            "cpmem_secret"
        );
        assert!(
            !format!("{s:?}").contains("cpmem_secret"),
            "the key must not show in Debug"
        );
    }

    #[test]
    fn the_study_data_folder_is_a_setting_and_a_missing_file_names_it() {
        let s = Settings::from_layers(None, &[], &[]).unwrap();
        assert_eq!(s.study_data, PathBuf::from("../shared/data/co-learning"));
        let s = Settings::from_layers(None, &[("study_data", "/data/study".into())], &[]).unwrap();
        assert_eq!(s.study_data, PathBuf::from("/data/study"));
        let missing = study_file(Path::new("/nowhere"), STUDY_CPS)
            .unwrap_err()
            .to_string();
        assert!(missing.contains("CPMEM_STUDY_DATA"), "{missing}");
        assert!(missing.contains("/nowhere"), "{missing}");
    }

    #[test]
    fn bad_values_are_reported() {
        assert!(Settings::from_layers(None, &[("store", "mongo".into())], &[]).is_err());
        assert!(Settings::from_layers(None, &[("bind", "nowhere".into())], &[]).is_err());
        assert!(
            Settings::from_layers(None, &[("janusgraph.url", "http://x".into())], &[]).is_err()
        );
    }
}
